"""The models the project ships (models/zoo): self-describing, runnable without torch, and the
default of ``strawpick perceive``."""

import json

import numpy as np

from strawpick.cli import main
from strawpick.runtime.descriptor import OnnxDescriptor
from strawpick.runtime.detector import DetectorConfig, OnnxDetector
from strawpick.runtime.embedding import OnnxEmbeddingHead, check_head_matches
from strawpick.runtime.onnx_meta import read_meta
from strawpick.runtime.zoo import DESCRIPTOR, DETECTOR, EMBEDDING_HEAD, shipped


def test_shipped_detector_describes_itself():
    meta = read_meta(shipped(DETECTOR))
    assert meta.kind == "detector" and meta.class_names == ("ripe", "unripe")
    # trained at 256 px with darknet's plain resize (the cfg has no letter_box)
    assert (meta.input_width, meta.input_height, meta.resize) == (256, 256, "resize")
    assert meta.precision == "fp16"


def test_shipped_detector_finds_a_red_berry_on_grey():
    image = np.full((480, 640, 3), 150, np.uint8)
    yy, xx = np.mgrid[:480, :640]
    # a red ellipse the size of a near berry in the simulated D435 view
    inside = ((xx - 320) / 22.0) ** 2 + ((yy - 240) / 30.0) ** 2 <= 1
    image[inside] = (200, 20, 30)
    dets = OnnxDetector(shipped(DETECTOR), DetectorConfig(conf_threshold=0.3)).detect(image)
    assert len(dets) >= 1
    best = int(np.argmax(dets.scores))
    x1, y1, x2, y2 = dets.boxes_xyxy[best]
    assert x1 < 320 < x2 and y1 < 240 < y2


def test_shipped_descriptor_gives_unit_features():
    meta = read_meta(shipped(DESCRIPTOR))
    image = np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8)
    boxes = np.array([[10, 10, 40, 60], [300, 200, 330, 250], [500, 100, 560, 190]], float)
    features = OnnxDescriptor(shipped(DESCRIPTOR)).features(image, boxes)
    assert (meta.input_height, meta.input_width, meta.dynamic_batch) == (32, 32, True)
    assert features.shape == (3, meta.feature_dim)
    assert np.allclose(np.linalg.norm(features, axis=1), 1.0, atol=1e-2)


def test_shipped_head_belongs_to_the_shipped_detector_and_tells_berries_apart():
    head_meta, detector_meta = read_meta(shipped(EMBEDDING_HEAD)), read_meta(shipped(DETECTOR))
    check_head_matches(head_meta, detector_meta)
    assert (head_meta.kind, head_meta.source_layer, head_meta.pool) == ("embedding_head", 16, 1)
    # two red berries and a green one, then the same three shifted by a few pixels
    image = np.full((480, 640, 3), 150, np.uint8)
    yy, xx = np.mgrid[:480, :640]
    centres = [(200, 240, (200, 20, 30)), (330, 200, (170, 30, 60)), (450, 260, (40, 160, 50))]
    for cx, cy, colour in centres:
        image[((xx - cx) / 22.0) ** 2 + ((yy - cy) / 28.0) ** 2 <= 1] = colour
    boxes = np.array([[cx - 22, cy - 28, cx + 22, cy + 28] for cx, cy, _ in centres], float)
    head = OnnxEmbeddingHead(shipped(EMBEDDING_HEAD), OnnxDetector(shipped(DETECTOR)))
    a = head.features(image, boxes)
    b = head.features(image, boxes + [[3, -2, 3, -2]])
    assert a.shape == (3, 128) and np.allclose(np.linalg.norm(a, axis=1), 1.0, atol=1e-4)
    # each berry is nearest to itself moved, not to another berry
    assert (np.argmax(a @ b.T, axis=1) == [0, 1, 2]).all()


def test_perceive_uses_the_shipped_models_by_default(tmp_path):
    assert (
        main(
            ["perceive", "--source", "sim", "cluster", "3", "--frames", "2", "--out", str(tmp_path)]
        )
        == 0
    )
    lines = (tmp_path / "snapshots.jsonl").read_text().splitlines()
    assert len(lines) == 2
    snapshot = json.loads(lines[0])
    assert snapshot["berries"], "the shipped detector found no berry in a cluster scene"
    assert "describe" in snapshot["latency_ms"]  # the shipped embedding head ran
