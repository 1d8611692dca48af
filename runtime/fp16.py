"""fp16 ONNX files run in fp32 on the CPU: the weights stay small on disk, the loop stays fast.

An fp16 export (``strawpick export onnx --precision fp16``: onnxruntime's float16 converter,
float32 inputs and outputs) halves the file, and on a GPU it runs in half precision. ONNX
Runtime's CPU provider, though, has few fp16 kernels and runs most of the graph through
inserted casts: on the 2-core x86_64 development machine the shipped yolov4-tiny-strawberry at
256 took 61 ms in fp16 against 39 ms for its fp32 export (same process, 2 threads), the
128x64 descriptor 748 ms against 328 ms for 30 crops.

So when a session would run on the CPU provider alone, :func:`upcast_fp16` rewrites the model
in memory before ONNX Runtime sees it: every float16 initializer, constant and value type
becomes float32 and every cast to float16 a cast to float32 (a no-op that ONNX Runtime's graph
optimiser removes). The result computes in fp32 with the fp16-rounded weights, so its outputs
are those of the fp32 export up to that rounding, closer than the fp16 graph's own. The file
on disk, its checksum in a bundle and its metadata are untouched.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def upcast_fp16(path: str | Path) -> bytes | None:
    """The serialised model of ``path`` with float16 replaced by float32, or None when the
    model holds no float16 (then load the file as it is)."""
    import onnx
    from onnx import TensorProto

    model = onnx.load(str(path))
    changed = _upcast_graph(model.graph, TensorProto.FLOAT16, TensorProto.FLOAT)
    return model.SerializeToString() if changed else None


def _upcast_tensor(tensor, f16: int, f32: int) -> bool:
    from onnx import numpy_helper

    if tensor.data_type != f16:
        return False
    values = numpy_helper.to_array(tensor).astype(np.float32)
    tensor.CopyFrom(numpy_helper.from_array(values, tensor.name))
    return True


def _upcast_graph(graph, f16: int, f32: int) -> bool:
    """Rewrite one graph (and its subgraphs) in place; True when anything changed."""
    from onnx import AttributeProto

    changed = False
    for tensor in graph.initializer:
        changed |= _upcast_tensor(tensor, f16, f32)
    for node in graph.node:
        for attr in node.attribute:
            if node.op_type == "Cast" and attr.name == "to" and attr.i == f16:
                attr.i = f32
                changed = True
            elif attr.type == AttributeProto.TENSOR:
                changed |= _upcast_tensor(attr.t, f16, f32)
            elif attr.type == AttributeProto.GRAPH:
                changed |= _upcast_graph(attr.g, f16, f32)
            elif attr.type == AttributeProto.GRAPHS:
                for sub in attr.graphs:
                    changed |= _upcast_graph(sub, f16, f32)
    for info in (*graph.input, *graph.output, *graph.value_info):
        if info.type.tensor_type.elem_type == f16:
            info.type.tensor_type.elem_type = f32
            changed = True
    return changed
