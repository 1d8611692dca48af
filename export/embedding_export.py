"""Export an embedding head to ONNX, tied to the detector export whose feature map it reads.

Two things are torch-side work here, done once on the training machine:

* :func:`find_layer_tensor` names the detector graph's tensor that holds a cfg layer's output.
  The exporter names intermediate tensors itself (``cat_3`` ...), so the name is found by
  value: every float tensor of the layer's shape is exposed, ONNX Runtime and the torch model
  run on the same input, and the one that equals the layer's output (within the file's
  precision) is it. Its name goes into the head's metadata.
* :func:`export_embedding_head` writes the head: inputs ``feature_map`` (1, C, H, W) float32
  and ``boxes`` (N, 4) xyxy network-input pixels (N dynamic), output ``features`` (N, D); and
  verifies ONNX Runtime against torch on real inputs, failing the export when they disagree.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import onnx
import torch

from strawpick import __version__
from strawpick.export.config import DEFAULT_OPSET
from strawpick.export.onnx_export import (
    ExportError,
    _torch_export_inputs,
    write_metadata,
)
from strawpick.models.darknet import Darknet
from strawpick.models.embedding_head import EmbeddingHead
from strawpick.runtime.fp16 import upcast_fp16
from strawpick.runtime.onnx_meta import ModelMeta, read_meta

#: largest |ONNX Runtime - torch| of the head's features accepted by the export
HEAD_TOLERANCE = 1e-4


def find_layer_tensor(detector_onnx: str | Path, model: Darknet, layer: int) -> str:
    """The name of the tensor of ``detector_onnx`` that holds cfg layer ``layer``'s output of
    ``model`` (the torch detector the file was exported from). Raises ExportError when no
    tensor matches (another model's file)."""
    import onnxruntime as ort

    meta = read_meta(detector_onnx)
    proto = onnx.load_from_string(upcast_fp16(detector_onnx) or Path(detector_onnx).read_bytes())
    inferred = onnx.shape_inference.infer_shapes(proto)
    x = torch.rand(
        1, 3, meta.input_height, meta.input_width, generator=torch.Generator().manual_seed(0)
    )
    model.eval()
    with torch.no_grad():
        outputs = model.forward_layers(x)
    if not 0 <= layer < len(outputs):
        raise ExportError(f"find_layer_tensor: layer {layer} not in 0..{len(outputs) - 1}")
    reference = outputs[layer].numpy()
    candidates = []
    for info in inferred.graph.value_info:
        dims = [d.dim_value for d in info.type.tensor_type.shape.dim]
        if info.type.tensor_type.elem_type == onnx.TensorProto.FLOAT and dims == list(
            reference.shape
        ):
            candidates.append(info)
    if not candidates:
        raise ExportError(
            f"{detector_onnx}: no tensor of layer {layer}'s shape {reference.shape} in the graph"
        )
    proto.graph.output.extend(candidates)
    session = ort.InferenceSession(proto.SerializeToString(), providers=["CPUExecutionProvider"])
    names = [c.name for c in candidates]
    values = session.run(names, {session.get_inputs()[0].name: x.numpy()})
    scale = float(np.abs(reference).max()) or 1.0
    errors = [float(np.abs(v - reference).max()) / scale for v in values]
    best = int(np.argmin(errors))
    # fp16 weights round each layer by ~1e-3 relative; a different tensor is off by O(1)
    if errors[best] > 2e-2:
        raise ExportError(
            f"{detector_onnx}: no tensor equals layer {layer}'s output (closest {names[best]!r}, "
            f"relative error {errors[best]:.3g}); was the file exported from this model?"
        )
    return names[best]


def head_meta(
    head: EmbeddingHead,
    detector: ModelMeta,
    source_tensor: str,
    opset: int = DEFAULT_OPSET,
    model_version: str = "0",
    train_config_hash: str = "",
) -> ModelMeta:
    """The metadata of ``head`` trained on the detector described by ``detector``."""
    return ModelMeta(
        kind="embedding_head",
        input_width=detector.input_width,
        input_height=detector.input_height,
        output="features",
        resize=detector.resize,
        feature_dim=head.config.feature_dim,
        dynamic_batch=True,
        opset=opset,
        model_version=model_version,
        train_config_hash=train_config_hash,
        strawpick_version=__version__,
        source_tensor=source_tensor,
        source_layer=head.config.layer,
        source_stride=head.stride,
        source_channels=head.channels,
        pool=head.config.pool,
        detector_version=detector.model_version,
        detector_config_hash=detector.train_config_hash,
    )


def export_embedding_head(
    head: EmbeddingHead,
    path: str | Path,
    meta: ModelMeta,
    feature_map: np.ndarray,
    boxes: np.ndarray,
) -> float:
    """Write ``head`` with ``meta`` (:func:`head_meta`) at ``path`` and verify it on one real
    (1, C, H, W) ``feature_map`` with its (N, 4) ``boxes``; returns the max abs difference
    between ONNX Runtime's and torch's features. Raises ExportError above HEAD_TOLERANCE."""
    import onnxruntime as ort

    head.eval()
    fmap = torch.as_tensor(np.asarray(feature_map, np.float32))
    b = torch.as_tensor(np.asarray(boxes, np.float32).reshape(-1, 4))
    if len(b) < 2:
        raise ExportError("export_embedding_head: verify on at least two boxes")
    dynamic: tuple[dict[int, Any], ...] = ({}, {0: torch.export.Dim("boxes", min=1, max=4096)})
    _torch_export_inputs(
        head, (fmap, b), Path(path), ["feature_map", "boxes"], ["features"], dynamic, meta.opset
    )
    write_metadata(path, meta)
    session = ort.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    got = session.run(None, {"feature_map": fmap.numpy(), "boxes": b.numpy()})[0]
    with torch.no_grad():
        want = head(fmap, b).numpy()
    diff = float(np.abs(got - want).max())
    print(f"embedding head: ONNX Runtime vs torch max abs diff {diff:.2e} on {len(b)} boxes")
    if diff > HEAD_TOLERANCE:
        Path(path).unlink()
        raise ExportError(
            f"export_embedding_head: ONNX Runtime and torch differ by {diff:.3g} "
            f"(> {HEAD_TOLERANCE}); the file was removed"
        )
    return diff
