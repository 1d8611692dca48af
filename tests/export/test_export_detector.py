"""Detector export: parity with torch, metadata round trip, failing verification."""

import dataclasses
from pathlib import Path

import numpy as np
import onnx
import pytest
import torch

from strawpick.export.onnx_export import (
    DetectorExportConfig,
    ExportError,
    config_hash,
    detector_meta,
)
from strawpick.export.pipeline import export_and_verify_detector, synthetic_images
from strawpick.export.verify import require, verify_detector
from strawpick.models.cfg import parse_cfg
from strawpick.models.darknet import Darknet
from strawpick.models.inference import DetectOptions, detect
from strawpick.models.weights import load_darknet_weights
from strawpick.preprocess import preprocess
from strawpick.runtime.detector import DetectorConfig, OnnxDetector
from strawpick.runtime.onnx_meta import ModelMeta, read_meta

NET_ONLY = "[net]\nwidth=64\nheight=32\nchannels=3\n"
GOLDEN = str(Path(__file__).resolve().parents[1] / "fixtures" / "darknet" / "micro-yolov4") + "/"


def micro() -> Darknet:
    torch.manual_seed(0)
    model = Darknet.from_file(GOLDEN + "micro-yolov4.cfg")
    load_darknet_weights(model, GOLDEN + "micro-yolov4.weights")
    return model.eval()


@pytest.fixture(scope="module")
def raw_export(tmp_path_factory):
    path = tmp_path_factory.mktemp("onnx") / "micro.onnx"
    lines = []
    result = export_and_verify_detector(
        micro(),
        path,
        DetectorExportConfig(model_version="7", train_config_hash="abc"),
        log=lines.append,
    )
    return result, lines


def test_raw_export_verifies_and_prints_the_difference(raw_export):
    result, lines = raw_export
    assert result.report.ok and result.report.max_abs_diff < 1e-3
    assert any("max abs diff" in line and "identical" in line for line in lines)
    assert sum(result.report.n_boxes) > 0  # the comparison compared something


def test_metadata_round_trip(raw_export):
    result, _ = raw_export
    meta = read_meta(result.path)
    assert meta == result.meta
    assert meta.class_names == ("ripe", "unripe")
    # the micro cfg has no letter_box: darknet trains it with a plain resize, so it exports so
    assert (meta.input_width, meta.input_height, meta.resize) == (96, 64, "resize")
    assert [h.stride for h in meta.heads] == [8, 4]
    assert [h.scale_x_y for h in meta.heads] == [1.05, 1.2]
    assert meta.heads[0].anchors == ((81, 82), (135, 169), (344, 319))
    assert meta.nms_kind == "diou" and meta.beta_nms == 0.6
    assert (meta.model_version, meta.train_config_hash) == ("7", "abc")
    # The props are plain ONNX metadata_props, readable without strawpick.
    props = {p.key: p.value for p in onnx.load(str(result.path)).metadata_props}
    assert ModelMeta.from_props(props) == meta
    assert props["strawpick.class_names"] == '["ripe", "unripe"]'


def test_decoded_dynamic_export_matches_torch(tmp_path):
    path = tmp_path / "decoded.onnx"
    config = DetectorExportConfig(output="decoded", dynamic_batch=True, resize="resize")
    result = export_and_verify_detector(micro(), path, config, log=lambda s: None)
    assert result.report.ok and result.meta.dynamic_batch
    images = synthetic_images(3, seed=5)
    x = np.stack([preprocess(im, 96, 64).tensor for im in images])
    assert verify_detector(str(path), micro(), x).ok  # batch of 3 through the dynamic axis
    # The runtime on decoded outputs gives the torch detector's detections.
    config = DetectorConfig(
        conf_threshold=0.6, obstacle_threshold=0.5, exact_preprocess=True, max_detections=1000
    )
    runtime = OnnxDetector(path, config)
    np.testing.assert_array_equal(runtime.thresholds, np.float32([0.6, 0.5]))  # ripe, unripe
    ours = runtime.detect_batch(images)
    theirs = detect(micro(), images, DetectOptions(class_conf=(0.6, 0.5), letterbox=False))
    assert sum(len(d) for d in theirs) > 0
    for a, b in zip(ours, theirs, strict=True):
        assert len(a) == len(b)
        np.testing.assert_allclose(np.sort(a.scores), np.sort(b.scores), atol=1e-4)


def test_verification_fails_when_the_model_differs(raw_export):
    result, _ = raw_export
    other = micro()
    with torch.no_grad():
        other.layers[0].conv.weight.mul_(1.5)
    x = np.stack([preprocess(im, 96, 64, True).tensor for im in synthetic_images(2)])
    report = verify_detector(str(result.path), other, x)
    assert not report.ok
    with pytest.raises(ExportError, match="disagrees"):
        require(report, "micro.onnx")


def test_wrong_class_names_are_refused(tmp_path):
    with pytest.raises(ExportError, match="classes"):
        export_and_verify_detector(
            micro(), tmp_path / "x.onnx", DetectorExportConfig(class_names=("a", "b", "c"))
        )


def test_config_hash_ignores_formatting(tmp_path):
    a, b = tmp_path / "a.yaml", tmp_path / "b.yaml"
    a.write_text("lr: 0.001\nmomentum: 0.949\n")
    b.write_text("momentum:   0.949   # darknet\nlr: 1.0e-3\n")
    assert config_hash(a) == config_hash(b) != config_hash(None)


def test_loss_and_onnx_metadata_see_the_cfgs_yolo_options():
    from strawpick.models.blocks import YoloBlock
    from strawpick.runtime.onnx_meta import HeadMeta
    from strawpick.train.yolo_loss import YoloLoss

    model = micro()
    layers = model.cfg.yolo_layers
    assert {layer.scale_x_y for layer in layers} == {1.05, 1.2}  # the cfg states non-defaults
    loss = YoloLoss(model.heads)
    for head, layer in zip(loss.heads, layers, strict=True):
        for f in dataclasses.fields(YoloBlock):
            assert getattr(head, f.name) == getattr(layer, f.name), f.name
    meta = detector_meta(model, DetectorExportConfig())
    assert [(h.anchors, h.scale_x_y, h.new_coords) for h in meta.heads] == [
        (layer.masked_anchors, layer.scale_x_y, layer.new_coords) for layer in layers
    ]
    assert (meta.nms_kind, meta.beta_nms) == ("diou", layers[-1].beta_nms)
    defaults = HeadMeta(((1.0, 1.0),), 8)
    plain = parse_cfg(NET_ONLY + "[yolo]\nanchors=4,5\n").yolo_layers[0]
    assert (defaults.scale_x_y, defaults.new_coords) == (plain.scale_x_y, plain.new_coords)
    assert ModelMeta("detector", 8, 8, "raw", ("a",), heads=(defaults,)).beta_nms == plain.beta_nms


def _blind() -> Darknet:
    """The micro network with the convolutions before its [yolo] layers giving objectness ~0."""
    model = micro()
    with torch.no_grad():
        for i, layer in enumerate(model.layers):
            if type(layer).__name__ == "YoloPassThrough":
                conv = model.layers[i - 1].conv
                conv.weight.zero_()
                conv.bias.fill_(-30.0)
    return model


def test_a_verification_that_compared_no_boxes_fails_unless_allowed(tmp_path):
    path = tmp_path / "blind.onnx"
    with pytest.raises(ExportError, match="compared no boxes.*--allow-empty"):
        export_and_verify_detector(_blind(), path, DetectorExportConfig(), log=lambda s: None)
    assert not path.exists()  # no unverified file left behind
    lines: list[str] = []
    result = export_and_verify_detector(
        _blind(), path, DetectorExportConfig(), log=lines.append, allow_empty=True
    )
    assert path.exists() and sum(result.report.n_boxes) == 0
    assert any("(0 boxes: no box was compared)" in line for line in lines)
    assert any(line.startswith("warning:") and "compared no boxes" in line for line in lines)


def test_a_wrong_images_folder_fails_before_the_export(tmp_path):
    path = tmp_path / "d.onnx"
    with pytest.raises(ExportError, match="not a folder of images"):
        export_and_verify_detector(
            micro(), path, DetectorExportConfig(), images=tmp_path / "nope", log=print
        )
    assert not path.exists()
