"""``strawpick train embedding-head`` end to end on rendered sequences: the head learns to
tell berries apart and comes out as an ONNX file tied to its detector."""

import json

import cv2
import numpy as np
import pytest

from strawpick import cli
from strawpick.datasets.mot import MotWriter
from strawpick.export.onnx_export import DetectorExportConfig, export_detector
from strawpick.models.darknet import Darknet
from strawpick.models.weights import load_darknet_weights
from strawpick.runtime.detector import OnnxDetector
from strawpick.runtime.embedding import OnnxEmbeddingHead
from strawpick.runtime.onnx_meta import read_meta
from strawpick.sim_eval.swing import SwingConfig, generate_swing_sequence

from .conftest import FIXTURES, MICRO_CFG

#: each berry index has its own colour in every sequence
COLOURS = np.array([[220, 30, 30], [30, 200, 40], [40, 60, 220], [230, 200, 30], [200, 40, 200]])


def render(root, name, seed):
    cfg = SwingConfig(n_berries=5, n_frames=45, unripe_fraction=0.0, occlusion_rate=0.0)
    frames = generate_swing_sequence(cfg, np.random.default_rng(seed))
    with MotWriter(root, name, 15, cfg.width, cfg.height) as w:
        for f in frames:
            image = np.full((cfg.height, cfg.width, 3), 90, np.uint8)
            for i in np.argsort(f.gt_visibility):
                x1, y1, x2, y2 = f.gt_boxes_xyxy[i]
                centre = (int((x1 + x2) / 2), int((y1 + y2) / 2))
                axes = (int((x2 - x1) / 2), int((y2 - y1) / 2))
                cv2.ellipse(image, centre, axes, 0, 0, 360, COLOURS[i].tolist(), -1)
            w.add_frame(
                image,
                gt_ids=f.gt_ids,
                gt_boxes_xyxy=f.gt_boxes_xyxy,
                gt_classes=f.gt_classes,
                gt_visibility=f.gt_visibility,
            )


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    root = tmp_path_factory.mktemp("head")
    render(root / "train", "train-a", 1)
    render(root / "val", "val-a", 2)
    model = Darknet.from_file(str(MICRO_CFG))
    load_darknet_weights(model, FIXTURES / "micro-yolov4.weights")
    export_detector(
        model.eval(), root / "det.onnx", DetectorExportConfig(resize="resize", model_version="d7")
    )
    return root


def test_train_embedding_head_cli(data, capsys):
    out = data / "run"
    code = cli.main(
        [
            "train",
            "embedding-head",
            "--detector",
            str(data / "det.onnx"),
            "--cfg",
            str(MICRO_CFG),
            "--weights",
            str(FIXTURES / "micro-yolov4.weights"),
            "--sequences",
            str(data / "train"),
            "--val-sequences",
            str(data / "val"),
            "--layer",
            "7",
            "--epochs",
            "15",
            "--out",
            str(out),
        ]
    )
    printed = capsys.readouterr().out
    assert code == 0, printed
    assert "ONNX Runtime vs torch max abs diff" in printed
    metrics = json.loads((out / "metrics.json").read_text())
    assert len(metrics["history"]) == 15 and (out / "history.png").exists()
    # five berries of five colours, seen again 16+ frames later: chance is rank-1 0.2
    assert metrics["best"]["rank1"] >= 0.8, metrics["best"]
    meta = read_meta(out / "embedding-head.onnx")
    assert (meta.kind, meta.detector_version, meta.source_layer) == ("embedding_head", "d7", 7)
    # the exported head runs in the perception runtime on its detector
    detector = OnnxDetector(data / "det.onnx")
    head = OnnxEmbeddingHead(out / "embedding-head.onnx", detector)
    image = np.full((480, 640, 3), 90, np.uint8)
    feats = head.features(image, np.array([[10.0, 10, 60, 60], [100, 100, 150, 170]]))
    assert feats.shape == (2, 128) and head.detector_runs == 1


def test_train_embedding_head_reports_missing_sequences(data, tmp_path, capsys):
    code = cli.main(
        [
            "train",
            "embedding-head",
            "--detector",
            str(data / "det.onnx"),
            "--cfg",
            str(MICRO_CFG),
            "--weights",
            str(FIXTURES / "micro-yolov4.weights"),
            "--sequences",
            str(tmp_path),
            "--val-sequences",
            str(data / "val"),
            "--layer",
            "7",
            "--out",
            str(tmp_path / "run"),
        ]
    )
    assert code == 2
    assert "no MOTChallenge sequence" in capsys.readouterr().err
