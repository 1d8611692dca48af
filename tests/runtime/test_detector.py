"""The ONNX Runtime detector against the torch detector, and its numpy decode against torch's."""

from pathlib import Path

import numpy as np
import pytest
import torch

from strawpick.export.onnx_export import DetectorExportConfig, export_detector, exported_head
from strawpick.export.pipeline import synthetic_images
from strawpick.models.darknet import Darknet
from strawpick.models.inference import DetectOptions, detect
from strawpick.models.weights import load_darknet_weights
from strawpick.models.yolo import decode
from strawpick.preprocess import darknet_resize, letterbox_geometry, preprocess, to_float
from strawpick.runtime.decode import decode_heads
from strawpick.runtime.detector import (
    DetectorConfig,
    OnnxDetector,
    choose_providers,
    fast_preprocess,
)
from strawpick.runtime.onnx_meta import MetadataError

GOLDEN = str(Path(__file__).resolve().parents[1] / "fixtures" / "darknet" / "micro-yolov4") + "/"


def micro() -> Darknet:
    model = Darknet.from_file(GOLDEN + "micro-yolov4.cfg")
    load_darknet_weights(model, GOLDEN + "micro-yolov4.weights")
    return model.eval()


@pytest.fixture(scope="module")
def onnx_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("det") / "micro.onnx"
    export_detector(micro(), path, DetectorExportConfig(resize="resize"))
    return path


@pytest.mark.parametrize("new_coords", [0, 1])
def test_numpy_decode_matches_torch_decode(new_coords):
    model = micro()
    torch.manual_seed(1)
    raws = [torch.randn(2, 3, 7, 8, 12), torch.randn(2, 3, 7, 16, 24)]
    if new_coords:
        raws = [torch.sigmoid(r) for r in raws]
        heads = [h.__class__(**{**h.__dict__, "new_coords": 1}) for h in model.heads]
    else:
        heads = model.heads
    boxes_t, obj_t, cls_t = decode(raws, heads, 96, 64)
    boxes, scores = decode_heads([r.numpy() for r in raws], _meta_heads_from(heads))
    np.testing.assert_allclose(boxes, boxes_t.numpy(), rtol=1e-5, atol=1e-4)
    np.testing.assert_allclose(scores, (obj_t[..., None] * cls_t).numpy(), rtol=1e-5, atol=1e-6)


def _meta_heads_from(heads):
    return [exported_head(h) for h in heads]


@pytest.mark.parametrize("letterbox", [False, True])
def test_fast_preprocess_matches_darknet_resize(letterbox):
    image = synthetic_images(1, seed=2)[0]
    info = letterbox_geometry(640, 480, 416, 416, letterbox)
    exact = preprocess(image, 416, 416, letterbox).tensor
    assert np.abs(fast_preprocess(image, info) - exact).max() < 1e-4
    small = to_float(image[:7, :9])
    np.testing.assert_allclose(
        fast_preprocess(image[:7, :9], letterbox_geometry(9, 7, 5, 3, False)),
        darknet_resize(small, 5, 3).transpose(2, 0, 1),
        atol=1e-4,
    )


def test_onnx_detector_gives_the_torch_detections(onnx_path):
    images = synthetic_images(4, seed=11)
    config = DetectorConfig(
        conf_threshold=0.6, obstacle_threshold=0.5, exact_preprocess=True, intra_op_threads=1
    )
    detector = OnnxDetector(onnx_path, config)
    ours = detector.detect_batch(images)
    options = DetectOptions(class_conf=tuple(detector.thresholds.tolist()), letterbox=False)
    theirs = detect(micro(), images, options)
    assert sum(len(d) for d in theirs) > 0
    for a, b in zip(ours, theirs, strict=True):
        assert len(a) == len(b)
        order_a = np.lexsort(a.boxes_xyxy.T[::-1])
        order_b = np.lexsort(b.boxes_xyxy.T[::-1])
        np.testing.assert_allclose(
            a.boxes_xyxy[order_a], b.boxes_xyxy[order_b], atol=0.05, rtol=1e-5
        )
        np.testing.assert_array_equal(a.classes[order_a], b.classes[order_b])
        assert a.boxes_xyxy.min() >= 0 and a.boxes_xyxy[:, 2].max() <= 640


def test_fast_and_exact_preprocessing_agree_on_detections(onnx_path):
    images = synthetic_images(2, seed=3)
    fast = OnnxDetector(onnx_path, DetectorConfig(conf_threshold=0.6)).detect_batch(images)
    exact = OnnxDetector(
        onnx_path, DetectorConfig(conf_threshold=0.6, exact_preprocess=True)
    ).detect_batch(images)
    for a, b in zip(fast, exact, strict=True):
        assert len(a) == len(b)
        np.testing.assert_allclose(np.sort(a.scores), np.sort(b.scores), atol=2e-3)


def test_providers_and_refusals(onnx_path, tmp_path):
    assert choose_providers("auto")[-1] == "CPUExecutionProvider"
    assert choose_providers("cpu") == ["CPUExecutionProvider"]
    with pytest.raises(ValueError, match="NoSuchExecutionProvider"):
        choose_providers("NoSuchExecutionProvider")
    import onnx

    model = onnx.load(str(onnx_path))
    del model.metadata_props[:]
    bare = tmp_path / "bare.onnx"
    onnx.save(model, str(bare))
    with pytest.raises(MetadataError, match="strawpick.kind"):
        OnnxDetector(bare)
