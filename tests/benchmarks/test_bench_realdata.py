"""benchmarks/bench_realdata.py: its held-out split, its recall table, its skip without the
photos, and the training part written as a dataset (the real photos only where ../shared has
them)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from strawpick.datasets import DetectionSet, read_dataset
from strawpick.datasets.types import Sample
from strawpick.metrics import GroundTruth
from strawpick.types import Detections

SCRIPT = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_realdata.py"
_spec = importlib.util.spec_from_file_location("bench_realdata", SCRIPT)
bench = sys.modules.setdefault("bench_realdata", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(bench)


def _sample(name: str) -> Sample:
    return Sample(f"train/images/{name}", 640, 640, np.zeros((0, 4)), np.zeros(0, np.int64))


def test_the_held_out_split_is_by_photo_number():
    assert bench.photo_number("train/images/IMG_3139_JPG.rf.ab12.jpg") == 3139
    assert bench.photo_number("x/photo.jpg") is None
    names = ["IMG_2793_JPG.rf.a.jpg", "IMG_3113_JPG.rf.b.jpg", "IMG_3139_JPG.rf.c.jpg",
             "IMG_3233_jpg.rf.d.jpg", "garden.jpg"]  # fmt: skip
    ds = DetectionSet(Path("."), ("ripe", "unripe"), tuple(_sample(n) for n in reversed(names)))
    held = [Path(s.image).name for s in bench.select_split(ds, "heldout").samples]
    train = [Path(s.image).name for s in bench.select_split(ds, "train").samples]
    assert held == ["IMG_3139_JPG.rf.c.jpg", "IMG_3233_jpg.rf.d.jpg"]
    assert train == ["IMG_2793_JPG.rf.a.jpg", "IMG_3113_JPG.rf.b.jpg", "garden.jpg"]
    assert len(bench.select_split(ds, "all").samples) == 5
    with pytest.raises(ValueError, match="split 'valid'"):
        bench.select_split(ds, "valid")


def test_recall_and_box_shapes_on_a_hand_made_case():
    truth = GroundTruth(
        np.array([[0, 0, 20, 10], [50, 50, 70, 60], [100, 100, 120, 110]], np.float32),
        np.zeros(3, np.int64), 200, 200,
    )  # fmt: skip
    det = Detections(
        np.array([[0, 0, 20, 10], [50, 50, 70, 70], [100, 100, 120, 110], [150, 150, 160, 180]],
                 np.float32),
        np.array([0.9, 0.8, 0.3, 0.95], np.float32),
        np.array([0, 0, 0, 1], np.int64),
    )  # fmt: skip
    high, low = bench.measure([det], [truth], ("ripe", "unripe"), [0.7, 0.25])
    # box 2 overlaps its berry at IoU 0.5 exactly: found; box 3 only over 0.25
    assert (high.found, high.labelled, low.found) == (2, 3, 3)
    assert high.recall == pytest.approx(2 / 3) and low.recall == 1.0
    assert (high.ripe_per_image, high.unripe_per_image, low.ripe_per_image) == (2, 1, 3)
    assert high.hw_matched == pytest.approx(0.75)  # h/w 0.5 and 1.0
    assert high.hw_found == pytest.approx(0.5) and high.hw_labelled == pytest.approx(0.5)
    assert "66.7%" in bench.table([high, low]) and "2/3" in bench.table([high, low])


def test_without_the_photos_it_skips(tmp_path, capsys):
    assert bench.main(["--data", str(tmp_path / "none")]) == 0
    assert "skipped" in capsys.readouterr().out


def test_the_train_part_is_written_as_a_dataset(roboflow_export, tmp_path):
    ds = bench.read_photos(roboflow_export)  # the fixture's photos are IMG_0000.. : all train
    assert ds.class_names == ("ripe", "unripe")
    out = bench.write_train(ds, tmp_path / "train")
    written = read_dataset(out)
    assert written.class_names == ("ripe", "unripe")
    assert len(written.samples) == len(ds.samples) == 6
    assert sorted(written.splits["train"]) == sorted(s.image for s in written.samples)
    assert sum(len(s.boxes_xyxy) for s in written.samples) == 5  # one valid photo is unlabelled
    assert {int(c) for s in written.samples for c in s.classes} == {0}


@pytest.mark.skipif(not (bench.DATA / "data.yaml").is_file(), reason="no ../shared/realdata")
def test_the_split_of_the_real_photos_keeps_the_sessions_apart():
    ds = bench.read_photos(bench.DATA)
    held, train = (bench.select_split(ds, s).samples for s in ("heldout", "train"))
    assert (len(held), len(train)) == (65, 237)
    assert (sum(len(s.boxes_xyxy) for s in held), sum(len(s.boxes_xyxy) for s in train)) == (
        254,
        1238,
    )
    numbers = sorted(bench.photo_number(s.image) for s in ds.samples)
    assert None not in numbers
    train_max = max(bench.photo_number(s.image) for s in train)
    assert train_max == 3113 and min(bench.photo_number(s.image) for s in held) == 3139
