"""Export the detector (a darknet YOLOv4) and the appearance descriptor to ONNX with metadata.

Exporter: torch's torch.export-based exporter (``dynamo=True``, which needs onnxscript). The
TorchScript exporter (``dynamo=False``) still works in torch 2.14 but warns that it is deprecated
and will be removed; the darknet graph is static (no data-dependent control flow), so the
torch.export path captures it exactly, at the price of a slower export (seconds, once).

Each file carries a :class:`~strawpick.runtime.onnx_meta.ModelMeta` in ``metadata_props``;
the metadata schema belongs to the runtime (the reader), which is pure Python and torch-free.
The parity check against torch is a separate step (:mod:`strawpick.export.verify`) that
:func:`strawpick.export.pipeline.export_and_verify` always runs.
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import warnings
from pathlib import Path
from typing import Any

import onnx
import torch
import yaml
from torch import nn

from strawpick import __version__
from strawpick.atomic import atomic_file
from strawpick.errors import StrawpickError
from strawpick.export.config import DescriptorExportConfig, DetectorExportConfig
from strawpick.models.darknet import Darknet
from strawpick.models.yolo import YoloHead, decode
from strawpick.runtime.onnx_meta import HeadMeta, ModelMeta


class ExportError(StrawpickError, RuntimeError):
    """An export that cannot be produced or that failed its verification (exit status 2: the
    model, its names or its options are what to fix; nothing is written)."""


class DecodedDetector(nn.Module):
    """Darknet + darknet's decode: (B, 3, H, W) -> boxes (B, N, 4) xyxy input pixels, scores
    (B, N, C) = objectness x class probability."""

    def __init__(self, model: Darknet, width: int, height: int) -> None:
        super().__init__()
        self.model, self.width, self.height = model, width, height

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        boxes, obj, cls = decode(self.model(x), self.model.heads, self.width, self.height)
        return boxes, obj.unsqueeze(-1) * cls


def config_hash(path: str | Path | None) -> str:
    """sha256 (16 hex digits) of a training config's content, independent of key order and
    formatting; "" when there is none."""
    if path is None:
        return ""
    data = yaml.safe_load(Path(path).read_text())
    canonical = json.dumps(data, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


def exported_head(head: YoloHead) -> HeadMeta:
    """What the runtime's decode needs of ``head``: its masked anchors, stride and box mode."""
    return HeadMeta(head.masked_anchors, head.stride, head.scale_x_y, head.new_coords)


def detector_meta(model: Darknet, config: DetectorExportConfig) -> ModelMeta:
    """The metadata describing ``model`` exported under ``config``."""
    width = config.input_width or model.net.width
    height = config.input_height or model.net.height
    classes = {h.classes for h in model.heads}
    if classes != {len(config.class_names)}:
        raise ExportError(
            f"the cfg's [yolo] layers have {sorted(classes)} classes but class_names has "
            f"{len(config.class_names)}: {config.class_names}"
        )
    stride = max(h.stride for h in model.heads)
    if width % stride or height % stride:
        raise ExportError(
            f"input {width}x{height} is not a multiple of the largest stride {stride}"
        )
    heads = tuple(exported_head(h) for h in model.heads)
    return ModelMeta(
        kind="detector",
        input_width=width,
        input_height=height,
        output=config.output,
        class_names=tuple(config.class_names),
        resize=config.resize or ("letterbox" if model.net.letter_box else "resize"),
        heads=heads,
        nms_kind="diou" if model.heads[-1].nms_kind == "diounms" else "greedy",
        beta_nms=model.heads[-1].beta_nms,
        dynamic_batch=config.dynamic_batch,
        batch_size=config.batch_size,
        opset=config.opset,
        model_version=config.model_version,
        train_config_hash=config.train_config_hash,
        strawpick_version=__version__,
    )


def write_metadata(path: str | Path, meta: ModelMeta) -> None:
    """Replace the strawpick entries of ``path``'s metadata_props with ``meta``."""
    model = onnx.load(str(path))
    kept = [p for p in model.metadata_props if not p.key.startswith("strawpick.")]
    del model.metadata_props[:]
    model.metadata_props.extend(kept)
    onnx.helper.set_model_props(model, {**{p.key: p.value for p in kept}, **meta.to_props()})
    model.producer_name = "strawpick"
    model.producer_version = __version__
    with atomic_file(path) as tmp:  # never half a model where the exported one was
        onnx.save(model, str(tmp))


def _torch_export(
    module: nn.Module,
    example: torch.Tensor,
    path: Path,
    output_names: list[str],
    dynamic_batch: bool,
    opset: int,
) -> None:
    dynamic: Any = None
    if dynamic_batch:
        dynamic = ({0: torch.export.Dim("batch", min=1, max=1024)},)
    _torch_export_inputs(module, (example,), path, ["images"], output_names, dynamic, opset)


def _torch_export_inputs(
    module: nn.Module,
    examples: tuple[torch.Tensor, ...],
    path: Path,
    input_names: list[str],
    output_names: list[str],
    dynamic_shapes: Any,
    opset: int,
) -> None:
    """torch.onnx.export (dynamo) of ``module`` on ``examples``, saved and checked."""
    path.parent.mkdir(parents=True, exist_ok=True)
    # The exporter reports its progress on stdout; keep a CLI's output to our own lines.
    with contextlib.redirect_stdout(io.StringIO()), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        program = torch.onnx.export(
            module,
            examples,
            dynamo=True,
            opset_version=opset,
            input_names=input_names,
            output_names=output_names,
            dynamic_shapes=dynamic_shapes,
            external_data=False,
            verbose=False,
        )
    if program is None:  # only the TorchScript exporter returns nothing
        raise ExportError(f"torch.onnx.export wrote no ONNX program for {path}")
    program.save(str(path))
    onnx.checker.check_model(str(path))


def export_detector(model: Darknet, path: str | Path, config: DetectorExportConfig) -> ModelMeta:
    """Write ``model`` (eval mode is set) as ONNX at ``path``; returns the metadata written.

    Input "images": (B, 3, H, W) float32 RGB / 255. Outputs: raw -> "head0", "head1", ...
    each (B, A, 5 + C, H_k, W_k); decoded -> "boxes" (B, N, 4) and "scores" (B, N, C).
    """
    meta = detector_meta(model, config)
    model.eval()
    batch = 2 if config.dynamic_batch else config.batch_size
    example = torch.rand(batch, 3, meta.input_height, meta.input_width)
    if config.output == "raw":
        module: nn.Module = model
        names = [f"head{i}" for i in range(len(model.heads))]
    else:
        module = DecodedDetector(model, meta.input_width, meta.input_height)
        names = ["boxes", "scores"]
    _torch_export(module, example, Path(path), names, config.dynamic_batch, config.opset)
    write_metadata(path, meta)
    return meta


def export_descriptor(
    model: nn.Module,
    path: str | Path,
    config: DescriptorExportConfig,
    *,
    input_width: int,
    input_height: int,
    feature_dim: int,
    input_mean: tuple[float, float, float] = (0.0, 0.0, 0.0),
    input_std: tuple[float, float, float] = (1.0, 1.0, 1.0),
) -> ModelMeta:
    """Write the descriptor (B, 3, H, W) RGB/255 normalised -> "features" (B, D) as ONNX."""
    meta = ModelMeta(
        kind="descriptor",
        input_width=input_width,
        input_height=input_height,
        output="features",
        resize="resize",
        input_mean=input_mean,
        input_std=input_std,
        feature_dim=feature_dim,
        dynamic_batch=config.dynamic_batch,
        batch_size=config.batch_size,
        opset=config.opset,
        model_version=config.model_version,
        train_config_hash=config.train_config_hash,
        strawpick_version=__version__,
    )
    model.eval()
    batch = 2 if config.dynamic_batch else config.batch_size
    example = torch.rand(batch, 3, input_height, input_width)
    _torch_export(model, example, Path(path), ["features"], config.dynamic_batch, config.opset)
    write_metadata(path, meta)
    return meta
