"""Localisation on synthetic RGB-D frames with known geometry (ray-cast spheres)."""

import importlib.util
import pathlib
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from strawpick.config import ConfigError
from strawpick.geometry import make_transform, rotation_z, transform_points
from strawpick.runtime.localisation import (
    LocalisationConfig,
    colour_mask,
    localise,
    mean_depths,
    pixel_ranges,
)

_spec = importlib.util.spec_from_file_location(
    "synthetic_scenes", pathlib.Path(__file__).with_name("synthetic_scenes.py")
)
scenes = sys.modules.setdefault("synthetic_scenes", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(scenes)
Sphere, render, INTR = scenes.Sphere, scenes.render, scenes.INTR

EYE = np.eye(4)


def _localise(color, depth, boxes, ripe, transform=EYE, config=None):
    return localise(color, depth, boxes, np.asarray(ripe), INTR, transform, config)


def test_single_ripe_berry_within_2mm():
    berry = Sphere((0.03, -0.02, 0.40), 0.015, scenes.RED)
    color, depth, boxes = render([berry])
    loc = _localise(color, depth, boxes, [True])
    assert loc.localised.tolist() == [True]
    assert np.abs(loc.centre_camera[0] - berry.centre).max() < 0.002
    assert np.abs(loc.size[0] - 2 * berry.radius).max() < 0.002
    assert loc.size[0, 0] == loc.size[0, 1]  # width = length


def test_unripe_berry_uses_the_green_mask():
    berry = Sphere((-0.05, 0.03, 0.35), 0.012, scenes.GREEN)
    color, depth, boxes = render([berry])
    assert (
        np.abs(_localise(color, depth, boxes, [False]).centre_camera[0] - berry.centre).max()
        < 0.002
    )
    # The same box taken as ripe has no red pixel: not localised, never a wrong depth.
    wrong = _localise(color, depth, boxes, [True])
    assert not wrong.localised[0] and np.isnan(wrong.centre_arm[0]).all()


def test_occluding_pixels_of_another_colour_are_removed():
    target = Sphere((0.0, 0.0, 0.45), 0.016, scenes.RED)
    leaf = Sphere((0.012, 0.0, 0.38), 0.012, scenes.GREEN)  # in front, covers part of the box
    color, depth, boxes = render([target, leaf])
    u0, v0, u1, v1 = pixel_ranges(boxes[:1], 640, 480)[0]
    naive = depth[v0:v1, u0:u1][depth[v0:v1, u0:u1] > 0].mean()
    berry_pixels = np.all(color[v0:v1, u0:u1] == scenes.RED, -1).mean()
    assert berry_pixels < 0.75  # the leaf really covers the box
    loc = _localise(color, depth, boxes[:1], [True])
    assert np.abs(loc.centre_camera[0] - target.centre).max() < 0.002
    # Without the colour step the depth would be biased towards the leaf by several mm.
    assert abs(naive - loc.depth[0]) > 0.005


def test_depth_holes_zeros_and_nans_are_ignored():
    berry = Sphere((0.02, 0.01, 0.50), 0.015, scenes.RED)
    color, depth, boxes = render([berry])
    rng = np.random.default_rng(0)
    holed = depth.copy()
    holes = rng.random(depth.shape)
    holed[holes < 0.3] = 0.0
    holed[(holes >= 0.3) & (holes < 0.5)] = np.nan
    loc = _localise(color, holed, boxes, [True])
    assert loc.localised[0]
    assert np.abs(loc.centre_camera[0] - berry.centre).max() < 0.002
    # Everything missing: reported as not localised.
    u0, v0, u1, v1 = pixel_ranges(boxes, 640, 480)[0]
    holed[v0:v1, u0:u1] = 0.0
    assert not _localise(color, holed, boxes, [True]).localised[0]


def test_too_few_valid_pixels_is_not_localised():
    berry = Sphere((0.0, 0.0, 0.40), 0.015, scenes.RED)
    color, depth, boxes = render([berry])
    config = LocalisationConfig(min_pixels=10**5)
    assert not _localise(color, depth, boxes, [True], config=config).localised[0]


def test_camera_to_arm_transform():
    berries = [
        Sphere((0.04, -0.03, 0.42), 0.015, scenes.RED),
        Sphere((-0.06, 0.02, 0.38), 0.013, scenes.GREEN),
    ]
    color, depth, boxes = render(berries)
    # Camera looking along arm +y, its x along arm +x, its y (down) along arm -z.
    rot = rotation_z(0.3) @ np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]])
    transform = make_transform(rot, [0.1, -0.2, 0.5])
    loc = _localise(color, depth, boxes, [True, False], transform)
    truth = transform_points(transform, np.array([b.centre for b in berries]))
    assert np.abs(loc.centre_arm - truth).max() < 0.002
    assert np.allclose(loc.centre_arm, transform_points(transform, loc.centre_camera))


@settings(max_examples=25, deadline=None)
@given(
    x=st.floats(-0.1, 0.1),
    y=st.floats(-0.08, 0.08),
    z=st.floats(0.25, 0.8),
    radius=st.floats(0.010, 0.022),
)
def test_error_under_2mm_anywhere_in_view(x, y, z, radius):
    berry = Sphere((x, y, z), radius, scenes.RED)
    color, depth, boxes = render([berry])
    loc = _localise(color, depth, boxes, [True])
    assert loc.localised[0]
    assert np.abs(loc.centre_camera[0] - berry.centre).max() < 0.002


def test_many_boxes_are_independent_of_order():
    rng = np.random.default_rng(3)
    berries = [
        Sphere(
            (rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.1), rng.uniform(0.35, 0.6)),
            0.014,
            scenes.RED if i % 2 else scenes.GREEN,
        )
        for i in range(12)
    ]
    color, depth, boxes = render(berries)
    ripe = np.array([i % 2 == 1 for i in range(12)])
    a = _localise(color, depth, boxes, ripe)
    order = rng.permutation(12)
    b = _localise(color, depth, boxes[order], ripe[order])
    np.testing.assert_array_equal(a.localised[order], b.localised)
    np.testing.assert_allclose(a.centre_arm[order], b.centre_arm)


def test_no_boxes():
    color, depth, _ = render([Sphere((0, 0, 0.4), 0.01, scenes.RED)])
    loc = _localise(color, depth, np.zeros((0, 4)), np.zeros(0, bool))
    assert loc.centre_arm.shape == (0, 3)


def test_config_rejects_bad_values():
    with pytest.raises(ConfigError, match="min_saturation"):
        LocalisationConfig(min_saturation=300)
    with pytest.raises(ValueError, match="min_depth"):
        LocalisationConfig(min_depth=1.0, max_depth=0.5)


def _mean_depths_box_by_box(color, depth, boxes, ripe, config):
    """Steps 1-3 the plain way: each box's own crop thresholded and averaged on its own."""
    height, width = depth.shape
    n = len(boxes)
    mean, count, ok = np.full(n, np.nan), np.zeros(n, np.int64), np.zeros(n, bool)
    for i, (u0, v0, u1, v1) in enumerate(pixel_ranges(boxes, width, height)):
        if u1 == u0 or v1 == v0:
            continue
        d = depth[v0:v1, u0:u1]
        with np.errstate(invalid="ignore"):
            in_range = (d >= config.min_depth) & (d <= config.max_depth)
        kept = colour_mask(color[v0:v1, u0:u1], ripe[i], config) & in_range
        count[i] = kept.sum()
        area = (u1 - u0) * (v1 - v0)
        ok[i] = count[i] >= max(config.min_pixels, config.min_fraction * area, 1)
        if ok[i]:
            mean[i] = d[kept].astype(np.float64).sum() / count[i]
    return mean, count, ok


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**16), n=st.integers(0, 25))
def test_strips_equal_box_by_box_thresholding(seed, n):
    rng = np.random.default_rng(seed)
    color = rng.integers(0, 256, (120, 160, 3)).astype(np.uint8)
    color[rng.random((120, 160)) < 0.4] = scenes.RED
    color[rng.random((120, 160)) < 0.2] = scenes.GREEN
    config = LocalisationConfig(min_pixels=3, min_fraction=0.01)
    depth = rng.uniform(0.0, 2.5, (120, 160)).astype(np.float32)
    depth[rng.random(depth.shape) < 0.1] = np.nan
    depth[rng.random(depth.shape) < 0.1] = 0.0
    depth[rng.random(depth.shape) < 0.05] = np.float32(config.min_depth)  # the range's edges
    depth[rng.random(depth.shape) < 0.05] = np.float32(config.max_depth)
    # boxes overlapping each other and the image's edges, some empty or inverted
    corner = rng.uniform(-20, 170, (n, 2))
    boxes = np.concatenate([corner, corner + rng.uniform(-5, 60, (n, 2))], axis=1)
    ripe = rng.random(n) < 0.6
    mean, count, ok = mean_depths(color, depth, boxes, ripe, config)
    want_mean, want_count, want_ok = _mean_depths_box_by_box(color, depth, boxes, ripe, config)
    np.testing.assert_array_equal(count, want_count)
    np.testing.assert_array_equal(ok, want_ok)
    np.testing.assert_allclose(mean, want_mean, rtol=1e-12)


def test_a_colour_whose_boxes_hold_no_pixel_is_not_localised():
    berry = Sphere((0.0, 0.0, 0.40), 0.015, scenes.RED)
    color, depth, boxes = render([berry])
    outside = np.array([[700.0, 10.0, 720.0, 30.0], [10.0, 10.0, 10.2, 30.0]])  # no pixel
    loc = _localise(color, depth, np.concatenate([boxes, outside]), [True, False, False])
    assert loc.localised.tolist() == [True, False, False]
    assert loc.n_pixels[1:].tolist() == [0, 0] and np.isnan(loc.depth[1:]).all()
