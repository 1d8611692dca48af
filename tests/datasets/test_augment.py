"""Augmentation keeps boxes on their objects; mosaic shape and boxes; config from the cfg."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from strawpick.datasets.augment import (
    AugmentConfig,
    AugmentParams,
    apply_params,
    draw_params,
    shift_hsv,
)
from strawpick.datasets.mosaic import Tile, draw_cut, mosaic

NET = (96, 64)


def _scene(width=160, height=120, box=(40, 30, 100, 70)):
    """Grey image (saturation 0) with one saturated red rectangle exactly filling ``box``."""
    image = np.full((height, width, 3), 128, dtype=np.uint8)
    x1, y1, x2, y2 = box
    image[y1:y2, x1:x2] = (230, 20, 20)
    return image, np.array([box], dtype=np.float64)


def _coloured_extent(image: np.ndarray) -> tuple[int, int, int, int] | None:
    sat = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)[..., 1]
    ys, xs = np.nonzero(sat > 100)
    if not len(xs):
        return None
    return xs.min(), ys.min(), xs.max() + 1, ys.max() + 1


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), letter_box=st.booleans())
def test_box_still_bounds_the_rectangle(seed, letter_box):
    cfg = AugmentConfig(hue=0.1, saturation=1.5, exposure=1.5, jitter=0.3, letter_box=letter_box)
    image, boxes = _scene()
    params = draw_params(np.random.default_rng(seed), cfg, (160, 120), NET)
    out, out_boxes, out_classes = apply_params(image, boxes, np.array([1]), params, NET)
    assert out.shape == (NET[1], NET[0], 3) and out.dtype == np.uint8
    extent = _coloured_extent(out)
    if extent is None:  # the crop missed the rectangle: the box must be gone too
        assert len(out_boxes) == 0
        return
    assert len(out_boxes) == 1 and out_classes.tolist() == [1]
    # bilinear resizing blurs the edge by up to a pixel
    np.testing.assert_allclose(out_boxes[0], extent, atol=1.5)
    assert np.all(out_boxes[0] >= 0) and out_boxes[0][2] <= NET[0] and out_boxes[0][3] <= NET[1]


def test_flip_mirrors_the_box():
    image, boxes = _scene()
    p = AugmentParams(0, 0, 0, 0, True, 0.0, 1.0, 1.0)
    out, out_boxes, _ = apply_params(image, boxes, np.array([0]), p, (160, 120))
    np.testing.assert_allclose(out_boxes[0], [60, 30, 120, 70])
    assert _coloured_extent(out) == (60, 30, 120, 70)


def test_letterbox_draw_keeps_the_aspect_ratio():
    cfg = AugmentConfig(jitter=0.0, letter_box=True, flip=False)
    p = draw_params(np.random.default_rng(0), cfg, (160, 80), (64, 64))
    sw, sh = 160 - p.pleft - p.pright, 80 - p.ptop - p.pbot
    assert sw / sh == pytest.approx(1.0, abs=0.02) and p.pleft == 0


def test_hsv_follows_darknet():
    rgb = np.array([[[200, 100, 50]]], dtype=np.uint8)
    h0, s0, v0 = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[0, 0].astype(float)
    out = cv2.cvtColor(shift_hsv(rgb, 0.1, 0.5, 1.2), cv2.COLOR_RGB2HSV)[0, 0].astype(float)
    assert out[0] == pytest.approx((h0 + 18) % 180, abs=1.5)
    assert out[1] == pytest.approx(s0 * 0.5, abs=3)
    assert out[2] == pytest.approx(min(255, v0 * 1.2), abs=2)
    assert shift_hsv(rgb, 0.0, 1.0, 1.0) is rgb


def test_rand_scale_range():
    cfg = AugmentConfig(saturation=1.5, exposure=1.5)
    rng = np.random.default_rng(3)
    draws = [draw_params(rng, cfg, (100, 100), (64, 64)) for _ in range(300)]
    dsat = np.array([d.dsat for d in draws])
    assert np.all((dsat >= 1 / 1.5 - 1e-9) & (dsat <= 1.5 + 1e-9))
    assert 0.35 < np.mean(dsat > 1) < 0.65  # inverted half of the time
    assert np.all(np.abs([d.dhue for d in draws]) <= 0.1)
    assert 0.35 < np.mean([d.flip for d in draws]) < 0.65


def test_from_net_reads_the_cfg():
    from strawpick.models.cfg import load_cfg
    from strawpick.models.zoo import cfg_path

    cfg = load_cfg(cfg_path("yolov4-tiny-strawberry"))
    aug = AugmentConfig.from_net(cfg.net, cfg.yolo_layers[-1])
    assert (aug.hue, aug.saturation, aug.exposure) == (0.1, 1.5, 1.5)
    assert aug.mosaic and aug.flip and not aug.letter_box and aug.jitter == 0.3
    assert AugmentConfig.from_net(cfg.net, cfg.yolo_layers[-1], mosaic=False).mosaic is False
    with pytest.raises(ValueError, match="unknown override 'blur'"):
        AugmentConfig.from_net(cfg.net, blur=1)
    with pytest.raises(ValueError, match="jitter"):
        AugmentConfig(jitter=0.7)


@pytest.mark.parametrize("bound", [False, True])
@pytest.mark.parametrize("seed", range(6))
def test_mosaic_shape_and_boxes_inside(bound, seed):
    rng = np.random.default_rng(seed)
    cfg = AugmentConfig(hue=0.0, jitter=0.3)
    tiles = []
    for k in range(4):
        image, boxes = _scene(box=(20 + 10 * k, 15, 90 + 10 * k, 80))
        p = draw_params(rng, cfg, (160, 120), NET, mosaic_index=k)
        out, b, c = apply_params(image, boxes, np.array([k % 2]), p, NET)
        tiles.append(Tile(out, b, c, p, (160, 120)))
    cut = draw_cut(rng, NET)
    assert 0.2 * NET[0] <= cut[0] <= 0.8 * NET[0] and 0.2 * NET[1] <= cut[1] <= 0.8 * NET[1]
    image, boxes, classes = mosaic(tiles, cut, NET, bound=bound)
    assert image.shape == (NET[1], NET[0], 3) and len(boxes) == len(classes)
    assert np.all(boxes >= 0) and np.all(boxes[:, [0, 2]] <= NET[0])
    assert np.all(boxes[:, [1, 3]] <= NET[1])
    assert np.all(boxes[:, 2] - boxes[:, 0] >= 1) and np.all(boxes[:, 3] - boxes[:, 1] >= 1)
    sat = cv2.cvtColor(image, cv2.COLOR_RGB2HSV)[..., 1]
    if bound:  # each box inside one quadrant
        for x1, y1, x2, y2 in boxes:
            assert (x2 <= cut[0] or x1 >= cut[0]) and (y2 <= cut[1] or y1 >= cut[1])
    for x1, y1, x2, y2 in boxes:  # each box lies on red pixels
        inner = sat[int(np.ceil(y1)) + 1 : int(y2) - 1, int(np.ceil(x1)) + 1 : int(x2) - 1]
        if inner.size:
            assert np.mean(inner > 100) > 0.9


def test_mosaic_needs_four_tiles():
    with pytest.raises(ValueError, match="4 tiles"):
        mosaic([], (10, 10), NET)
