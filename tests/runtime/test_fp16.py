"""fp16 files on the CPU provider: rewritten to fp32 in memory, metadata kept, same outputs."""

from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
from onnx import TensorProto, helper, numpy_helper

from strawpick.export.quantise import to_fp16
from strawpick.runtime.detector import make_session
from strawpick.runtime.fp16 import upcast_fp16


def _conv_model(path: Path) -> Path:
    rng = np.random.default_rng(0)
    w = numpy_helper.from_array(rng.normal(size=(4, 3, 3, 3)).astype(np.float32), "w")
    b = numpy_helper.from_array(rng.normal(size=4).astype(np.float32), "b")
    scale = numpy_helper.from_array(np.float32(0.37).reshape(()), "scale_value")
    nodes = [
        helper.make_node("Conv", ["x", "w", "b"], ["c"], pads=[1, 1, 1, 1]),
        helper.make_node("Constant", [], ["s"], value=scale),
        helper.make_node("Mul", ["c", "s"], ["m"]),
        helper.make_node("LeakyRelu", ["m"], ["y"], alpha=0.1),
    ]
    graph = helper.make_graph(
        nodes,
        "g",
        [helper.make_tensor_value_info("x", TensorProto.FLOAT, [2, 3, 8, 8])],
        [helper.make_tensor_value_info("y", TensorProto.FLOAT, [2, 4, 8, 8])],
        initializer=[w, b],
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 18)])
    helper.set_model_props(model, {"strawpick": '{"kind": "detector"}'})
    onnx.save(model, str(path))
    return path


def _run(model: str | bytes, x: np.ndarray) -> np.ndarray:
    session = ort.InferenceSession(model, providers=["CPUExecutionProvider"])
    return session.run(None, {"x": x})[0]


def _types(model: onnx.ModelProto) -> set[int]:
    g = model.graph
    types = {t.data_type for t in g.initializer}
    types |= {a.t.data_type for n in g.node for a in n.attribute if a.type == a.TENSOR}
    types |= {a.i for n in g.node if n.op_type == "Cast" for a in n.attribute if a.name == "to"}
    types |= {v.type.tensor_type.elem_type for v in (*g.input, *g.output, *g.value_info)}
    return types


@pytest.fixture
def models(tmp_path: Path) -> tuple[Path, Path]:
    fp32 = _conv_model(tmp_path / "m.onnx")
    fp16 = tmp_path / "m.fp16.onnx"
    to_fp16(fp32, fp16)
    return fp32, fp16


def test_upcast_removes_every_float16_and_keeps_the_metadata(models) -> None:
    _, fp16 = models
    assert TensorProto.FLOAT16 in _types(onnx.load(str(fp16)))
    data = upcast_fp16(fp16)
    assert data is not None
    up = onnx.load_from_string(data)
    assert TensorProto.FLOAT16 not in _types(up)
    assert {p.key: p.value for p in up.metadata_props} == {"strawpick": '{"kind": "detector"}'}


def test_upcast_outputs_are_the_fp32_model_with_rounded_weights(models) -> None:
    fp32, fp16 = models
    x = np.random.default_rng(1).normal(size=(2, 3, 8, 8)).astype(np.float32)
    ref, half = _run(str(fp32), x), _run(str(fp16), x)
    up = _run(upcast_fp16(fp16), x)
    # weights rounded to fp16 (relative 2**-11) on sums of 27 products of size ~1
    np.testing.assert_allclose(up, ref, atol=5e-3)
    assert np.abs(up - ref).max() < np.abs(half - ref).max()


def test_fp32_file_is_left_as_it_is(models) -> None:
    fp32, _ = models
    assert upcast_fp16(fp32) is None


def test_session_upcasts_on_the_cpu_unless_told_not_to(models) -> None:
    _, fp16 = models
    x = np.random.default_rng(2).normal(size=(2, 3, 8, 8)).astype(np.float32)
    up = make_session(fp16, 1, "all", "cpu").run(None, {"x": x})[0]
    kept = make_session(fp16, 1, "all", "cpu", upcast_fp16_on_cpu=False).run(None, {"x": x})[0]
    np.testing.assert_array_equal(up, _run(upcast_fp16(fp16), x))
    np.testing.assert_array_equal(kept, _run(str(fp16), x))
    assert not np.array_equal(up, kept)
