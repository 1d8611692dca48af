"""``strawpick train embedding-head`` end to end on rendered sequences: the head learns to
tell berries apart and comes out as an ONNX file tied to its detector."""

import json

import numpy as np
import pytest

from strawpick import cli
from strawpick.export.onnx_export import DetectorExportConfig, export_detector
from strawpick.models.darknet import Darknet
from strawpick.models.weights import load_darknet_weights
from strawpick.runtime.detector import OnnxDetector
from strawpick.runtime.embedding import OnnxEmbeddingHead
from strawpick.runtime.onnx_meta import read_meta

from .conftest import FIXTURES, MICRO_CFG


@pytest.fixture(scope="module")
def data(tmp_path_factory, ellipse_sequence):
    """One training and one validation sequence, each berry in its own colour (the same
    colour per berry index in both), and the micro detector's export."""
    root = tmp_path_factory.mktemp("head")
    ellipse_sequence(root / "train", "train-a", 1, 45, frame_rate=15)
    ellipse_sequence(root / "val", "val-a", 2, 45, frame_rate=15)
    model = Darknet.from_file(str(MICRO_CFG))
    load_darknet_weights(model, FIXTURES / "micro-yolov4.weights")
    export_detector(
        model.eval(), root / "det.onnx", DetectorExportConfig(resize="resize", model_version="d7")
    )
    return root


def train_cli(data, sequences, out, *more):
    """``strawpick train embedding-head`` on the micro detector's layer 7."""
    return cli.main(
        ["train", "embedding-head", "--detector", str(data / "det.onnx")]
        + ["--cfg", str(MICRO_CFG), "--weights", str(FIXTURES / "micro-yolov4.weights")]
        + ["--sequences", str(sequences), "--val-sequences", str(data / "val")]
        + ["--layer", "7", "--out", str(out), *more]
    )


def test_train_embedding_head_cli(data, capsys):
    out = data / "run"
    code = train_cli(data, data / "train", out, "--epochs", "15")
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
    code = train_cli(data, tmp_path, tmp_path / "run")
    assert code == 2
    assert "no MOTChallenge sequence" in capsys.readouterr().err
