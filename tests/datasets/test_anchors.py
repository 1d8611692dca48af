"""darknet's k-means anchors on a hand-built set, and anchors written into a cfg."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from strawpick import cli
from strawpick.datasets import DetectionSet, Sample, read_dataset
from strawpick.datasets.anchors import (
    box_sizes,
    calc_anchors,
    iou_wh,
    kmeans_iou,
    rewrite_cfg_anchors,
    unowned_anchors,
    unowned_warning,
    write_cfg_anchors,
)
from strawpick.models.cfg import parse_cfg
from strawpick.models.zoo import cfg_path

TRUE_SIZES = np.array([[12.0, 10.0], [30.0, 60.0], [100.0, 50.0]])  # network pixels at 208x208


def hand_built(rng: np.random.Generator, per_cluster: int = 40) -> DetectionSet:
    """Boxes of three sizes (+-5 %) in 416x416 images: at a 208 network they are TRUE_SIZES."""
    samples = []
    for i in range(per_cluster):
        boxes = []
        for w, h in TRUE_SIZES * 2 * rng.uniform(0.95, 1.05, size=(3, 2)):
            x, y = rng.uniform(0, 416 - w), rng.uniform(0, 416 - h)
            boxes.append([x, y, x + w, y + h])
        samples.append(Sample(f"{i}.jpg", 416, 416, np.array(boxes), np.zeros(3)))
    return DetectionSet(Path("/data"), ("ripe",), tuple(samples))


def test_kmeans_finds_the_three_sizes():
    ds = hand_built(np.random.default_rng(0))
    result = calc_anchors(ds, 3, 208, 208, seed=1)
    assert result.n_boxes == 120
    areas = result.anchors[:, 0] * result.anchors[:, 1]
    assert np.all(np.diff(areas) > 0)  # sorted by area, smallest first
    np.testing.assert_allclose(result.anchors, TRUE_SIZES, rtol=0.03)
    assert result.avg_iou > 0.9
    assert result.cfg_value(208) == "12,10, 30,60, 100,50"


def test_kmeans_is_reproducible_and_matches_iou_assignment():
    sizes = np.random.default_rng(2).uniform(5, 100, size=(200, 2))
    c1, _ = kmeans_iou(sizes, 5, np.random.default_rng(4))
    c2, _ = kmeans_iou(sizes, 5, np.random.default_rng(4))
    np.testing.assert_array_equal(c1, c2)
    # at convergence every centre is the mean of the boxes nearest to it by IoU
    nearest = np.argmax(iou_wh(sizes, c1), axis=1)
    for j in range(5):
        np.testing.assert_allclose(c1[j], sizes[nearest == j].mean(axis=0))
    with pytest.raises(ValueError, match="too few"):
        kmeans_iou(sizes[:3], 5, np.random.default_rng(0))


def test_rewrite_keeps_num_and_parses(tmp_path):
    ds = hand_built(np.random.default_rng(1), per_cluster=4)
    result = calc_anchors(ds, 6, 416, 416)
    out = write_cfg_anchors(cfg_path("yolov4-tiny-strawberry"), tmp_path / "new.cfg", result, 416)
    cfg = parse_cfg(out.read_text(), str(out))
    for layer in cfg.yolo_layers:
        assert layer.num == 6
        np.testing.assert_allclose(layer.anchors, np.round(result.anchors))
    original = parse_cfg(cfg_path("yolov4-tiny-strawberry").read_text())
    assert [y.mask for y in cfg.yolo_layers] == [y.mask for y in original.yolo_layers]


def test_rewrite_with_another_anchor_count_fixes_masks_and_filters():
    text = cfg_path("yolov4-strawberry").read_text()
    anchors = ", ".join(f"{10 * i},{12 * i}" for i in range(1, 7))
    cfg = parse_cfg(rewrite_cfg_anchors(text, anchors, 6))
    original = parse_cfg(text)
    first = [min(y.mask) for y in original.yolo_layers]
    ranks = np.argsort(np.argsort(first))
    for layer, rank in zip(cfg.yolo_layers, ranks, strict=True):
        assert layer.num == 6 and layer.mask == (2 * rank, 2 * rank + 1)
        conv = cfg.layers[layer.index - 1]
        assert conv.filters == 2 * (layer.classes + 5)
    with pytest.raises(ValueError, match="cannot be shared by 3"):
        rewrite_cfg_anchors(text, anchors, 4)


def test_cli_anchors_writes_a_cfg(make_set, tmp_path, capsys):
    ds = make_set("yolo", n=4)
    out = tmp_path / "anchored.cfg"
    argv = [
        "data",
        "anchors",
        str(ds.root),
        "--cfg",
        str(cfg_path("yolov4-tiny-strawberry")),
        "-k",
        "3",
        "--out",
        str(out),
    ]
    assert cli.main(argv) == 2  # 3 anchors cannot be shared by 2 [yolo] layers
    assert not out.exists()
    assert "cannot be shared by 2 [yolo] layers" in capsys.readouterr().err
    argv[argv.index("-k") + 1] = "6"
    assert cli.main(argv) == 0
    printed = capsys.readouterr().out
    assert "avg IoU =" in printed and "anchors = " in printed
    assert len(parse_cfg(out.read_text()).yolo_layers[0].anchors) == 6
    # the cfg's own anchors scored on the same boxes, so that a team can decide to keep them
    new, own = (float(v) for v in re.findall(r"avg IoU = ([\d.]+) %", printed))
    ds_train = read_dataset(ds.root)
    sizes = box_sizes(
        ds_train.subset("train") if "train" in ds_train.splits else ds_train, 416, 416
    )
    anchors = np.array(
        parse_cfg(cfg_path("yolov4-tiny-strawberry").read_text()).yolo_layers[0].anchors
    )
    assert own == pytest.approx(100 * np.mean(np.max(iou_wh(sizes, anchors), axis=1)), abs=0.01)
    assert new >= own - 1e-6  # k-means on these boxes fits them at least as well


TINY_ANCHORS = np.array([[10, 14], [23, 27], [37, 58], [81, 82], [135, 169], [344, 319]], float)
TINY_MASKS = [(3, 4, 5), (1, 2, 3)]  # darknet's yolov4-tiny.cfg: anchor 0 in no mask


def test_unowned_anchor_counts_the_boxes_that_train_nothing():
    # small unripe berries at a 256 network: 10 x 20 px -> best anchor 0 (IoU 0.70 vs 0.36)
    sizes = np.array([[10.0, 20.0]] * 3 + [[20.0, 30.0]])
    lost = unowned_anchors(sizes, TINY_ANCHORS, TINY_MASKS)
    assert lost == [(0, 0.75)]
    line = unowned_warning(sizes, TINY_ANCHORS, TINY_MASKS)
    assert "anchor 0 (10x14)" in line and "75.0% of the boxes" in line and "no [yolo] mask" in line
    assert unowned_warning(sizes, TINY_ANCHORS, [(3, 4, 5), (0, 1, 2)]) == ""
    assert unowned_warning(sizes[3:], TINY_ANCHORS, TINY_MASKS) == ""  # nobody's best: silent


def _tiny_with_masks(second: str) -> str:
    text = cfg_path("yolov4-tiny-strawberry").read_text()
    text = re.sub(r"anchors = .*", "anchors = 10,14, 23,27, 37,58, 81,82, 135,169, 344,319", text)
    masks = [m.start() for m in re.finditer(r"mask = .*", text)]
    end = text.index("\n", masks[1])
    return text[: masks[1]] + f"mask = {second}" + text[end:]


def test_trainer_warns_of_unowned_anchors_before_training():
    from strawpick.train.detector.trainer import _anchor_warnings

    small = np.array([[0.0, 0.0, 25.0, 38.0]])  # 10 x 20 px at 256 from 640 x 480
    ds = DetectionSet(Path("/d"), ("ripe",), (Sample("a.jpg", 640, 480, small, np.zeros(1)),))
    (line,) = _anchor_warnings(parse_cfg(_tiny_with_masks("1,2,3")), ds, (256, 256))
    assert line.startswith("at 256x256, anchor 0 (10x14)") and "100.0% of the boxes" in line
    assert _anchor_warnings(parse_cfg(_tiny_with_masks("0,1,2")), ds, (256, 256)) == []
    assert _anchor_warnings(parse_cfg(_tiny_with_masks("1,2,3")), ds, (416, 416)) == []


def test_bundled_tiny_cfg_owns_every_anchor():
    """The shipped cfg puts every anchor in a mask (darknet's tiny quirk is fixed there)."""
    cfg = parse_cfg(cfg_path("yolov4-tiny-strawberry").read_text())
    owned = sorted(a for y in cfg.yolo_layers for a in y.mask)
    assert owned == list(range(cfg.yolo_layers[0].num))
