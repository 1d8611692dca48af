"""Intermediate tensors of an ONNX model as extra graph outputs, added in memory.

An embedding head (:mod:`strawpick.runtime.embedding`) pools appearance features from a
feature map inside the detector's graph. Rather than exporting a second variant of every
detector, the runtime asks ONNX Runtime for that tensor as one more output of the same run:
:func:`expose_outputs` appends it to the graph's outputs before the session is built. The
network computes exactly what it computed before; ONNX Runtime only keeps that buffer alive
to hand it back (about 1 MB for a 256x32x32 map). The file on disk and its checksum are
untouched.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from strawpick.runtime.onnx_meta import MetadataError


def expose_outputs(model: str | Path | bytes, names: Sequence[str]) -> bytes:
    """The serialised model of ``model`` (a path or serialised bytes) with the tensors
    ``names`` added to its outputs (after the model's own, in the order given).

    Raises MetadataError naming the tensor when the graph does not produce it.
    """
    import onnx

    proto = onnx.load_from_string(model) if isinstance(model, bytes) else onnx.load(str(model))
    graph = proto.graph
    produced = {name for node in graph.node for name in node.output}
    outputs = {o.name for o in graph.output}
    missing = [n for n in names if n not in produced and n not in outputs]
    if missing:
        raise MetadataError(
            f"expose_outputs: the model computes no tensor named {missing} (an embedding head "
            "made for another detector export?)"
        )
    inferred = onnx.shape_inference.infer_shapes(proto).graph.value_info
    types = {info.name: info for info in inferred}
    for name in names:
        if name in outputs:
            continue
        info = types.get(name)
        if info is None:  # shape inference gave up: the type alone is enough for ONNX Runtime
            info = onnx.helper.make_tensor_value_info(name, onnx.TensorProto.FLOAT, None)
        graph.output.append(info)
        outputs.add(name)
    return proto.SerializeToString()
