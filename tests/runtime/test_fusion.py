"""Two camera views fused in the arm frame: exact geometry (ray-cast spheres seen by two
cameras), the fusion rule, and track ids shared across the views."""

import importlib.util
import pathlib
import sys

import numpy as np
import pytest

from strawpick.geometry import invert_transform, make_transform, transform_points
from strawpick.runtime.fusion import FusionConfig, ViewBerries, fuse
from strawpick.runtime.perception import PerceptionConfig, PerceptionLoop
from strawpick.runtime.tracking.tracker import TrackerConfig

_spec = importlib.util.spec_from_file_location(
    "synthetic_scenes", pathlib.Path(__file__).with_name("synthetic_scenes.py")
)
scenes = sys.modules.setdefault("synthetic_scenes", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(scenes)


def look_at(position, target):
    """(4, 4) optical frame (x right, y down, z forward, image up = arm +z) -> arm frame."""
    z = np.subtract(target, position).astype(float)
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return make_transform(np.stack([x, np.cross(z, x), z], axis=1), np.asarray(position, float))


CAM_A = look_at((0.0, 0.0, 0.0), (0.0, 1.0, 0.0))  # the main camera, along arm +y
CAM_B = look_at((0.3, 0.1, 0.0), (0.0, 0.4, 0.0))  # beside it, converging at 45 deg

FRONT = ((0.0, 0.35, 0.0), 0.016, scenes.RED)  # in front of HIDDEN from camera A
HIDDEN = ((0.0, 0.42, 0.0), 0.014, scenes.GREEN)  # behind FRONT from A, seen from B
PAIR = (((0.1, 0.4, 0.04), 0.015, scenes.RED), ((0.1, 0.4, 0.075), 0.015, scenes.RED))


def _in(camera_to_arm, spheres):
    """Arm-frame spheres -> the camera's Sphere list."""
    a2c = invert_transform(camera_to_arm)
    return [
        scenes.Sphere(tuple(transform_points(a2c, np.array([c]))[0]), r, rgb)
        for c, r, rgb in spheres
    ]


def _loop(world_frames, cameras=(CAM_A, CAM_B), fusion=None):
    cams = [scenes.SceneCamera([_in(c, s) for s in world_frames]) for c in cameras]
    config = PerceptionConfig(tracker=TrackerConfig(n_init=2), fusion=fusion or FusionConfig())
    return PerceptionLoop(
        cams[0],
        scenes.BlobDetector(),
        cameras[0],
        config,
        extra_views=list(zip(cams[1:], cameras[1:], strict=True)),
    )


def _nearest(snap, centre):
    return min(snap.berries, key=lambda b: np.linalg.norm(b.box.center - centre))


def test_views_fuse_into_one_set_of_berries():
    world = [FRONT, HIDDEN, *PAIR]
    one = _loop([world], cameras=(CAM_A,)).snapshot()
    snap = _loop([world]).snapshot()
    # camera A alone: the front berry and the pair, not the berry behind the front one
    assert len(one.berries) == 3
    assert sorted(b.cls for b in one.berries) == ["ripe", "ripe", "ripe"]
    # both: each berry once (the three both views see fused), the hidden one appears
    assert len(snap.berries) == 4
    for centre, _, rgb in world:
        berry = _nearest(snap, np.array(centre))
        assert np.linalg.norm(berry.box.center - centre) < 0.006
        assert berry.cls == ("ripe" if rgb == scenes.RED else "unripe")
    hidden = _nearest(snap, np.array(HIDDEN[0]))
    assert hidden.cls == "unripe"
    # the hidden berry's box in camera A's image is its projection: inside the front berry's
    front = _nearest(snap, np.array(FRONT[0]))
    hb, fb = hidden.box_xyxy, front.box_xyxy
    assert fb[0] <= hb[0] < hb[2] <= fb[2] and fb[1] <= hb[1] < hb[3] <= fb[3]


def test_fused_centre_is_the_pixel_weighted_mean_of_the_views():
    loop = _loop([[FRONT, *PAIR]])
    loop.snapshot()
    step = loop.last
    assert len(step.views) == 2
    a, b = step.views
    front = np.array(FRONT[0])
    ia = int(np.argmin(np.linalg.norm(a.localisation.centre_arm - front, axis=1)))
    ib = int(np.argmin(np.linalg.norm(b.localisation.centre_arm - front, axis=1)))
    wa, wb = a.localisation.n_pixels[ia], b.localisation.n_pixels[ib]
    expected = (wa * a.localisation.centre_arm[ia] + wb * b.localisation.centre_arm[ib]) / (wa + wb)
    k = int(np.argmin(np.linalg.norm(step.localisation.centre_arm - front, axis=1)))
    np.testing.assert_allclose(step.localisation.centre_arm[k], expected, atol=1e-12)
    assert step.localisation.n_pixels[k] == wa + wb
    # the nearer view (A: 0.35 m, B: 0.39 m) kept more of the berry's pixels
    assert wa > wb


def test_two_close_berries_stay_two_even_within_the_distance():
    # the pair is 35 mm apart: with a 50 mm association radius each view's berry joins one
    loop = _loop([list(PAIR)], fusion=FusionConfig(max_distance=0.05))
    snap = loop.snapshot()
    assert len(snap.berries) == 2
    for centre, _, _ in PAIR:
        assert np.linalg.norm(_nearest(snap, np.array(centre)).box.center - centre) < 0.006


def test_track_ids_are_shared_across_views():
    # a ripe berry behind FRONT from A (seen by B only) for three frames, then FRONT is
    # picked away and A sees it too: one track id throughout
    behind = ((0.0, 0.42, 0.0), 0.014, scenes.RED)
    frames = [[FRONT, behind]] * 3 + [[behind]] * 3
    loop = _loop(frames)
    ids = []
    for k in range(6):
        snap = loop.snapshot()
        berry = _nearest(snap, np.array(behind[0]))
        assert np.linalg.norm(berry.box.center - behind[0]) < 0.006
        ids.append(berry.track_id)
        if k == 2:
            assert loop.last.views[0].localisation.localised.sum() == 1  # A: FRONT only
    assert ids[0] is None  # a new track is confirmed on its second frame (n_init 2)
    assert ids[1] is not None and len(set(ids[1:])) == 1


def _view(centres, cls, weight=None):
    c = np.array(centres, float).reshape(-1, 3)
    n = len(c)
    return ViewBerries(
        c,
        np.full((n, 3), 0.03),
        np.array(cls, np.int64),
        np.linspace(0.9, 0.8, n),
        np.ones(n) if weight is None else np.array(weight, float),
    )


def test_fuse_rule_on_exact_numbers():
    v0 = _view([[0, 0, 0], [0.1, 0, 0]], [0, 0], [30, 10])
    v1 = _view([[0.01, 0, 0], [0.1, 0, 0.003], [0.5, 0, 0]], [0, 1, 0], [10, 10, 5])
    f = fuse([v0, v1], FusionConfig(max_distance=0.02))
    assert len(f) == 4  # (0) fused; (1) not: other class; v1's third is new
    np.testing.assert_allclose(f.centre[0], [0.0025, 0, 0])  # (30 * 0 + 10 * 0.01) / 40
    np.testing.assert_array_equal(f.members, [[0, 0], [1, -1], [-1, 1], [-1, 2]])
    np.testing.assert_array_equal(f.cls, [0, 0, 1, 0])
    assert f.score[0] == pytest.approx(0.9)
    # the Hungarian pairing, not greedy: v1's berry at 0.011 is nearest v0's second (9 mm),
    # but pairing it with the first lets v1's other berry (29 mm from the first) join too
    v0 = _view([[0, 0, 0], [0.02, 0, 0]], [0, 0])
    v1 = _view([[0.011, 0, 0], [0.029, 0, 0]], [0, 0])
    f = fuse([v0, v1], FusionConfig(max_distance=0.02))
    np.testing.assert_array_equal(f.members, [[0, 0], [1, 1]])
    # one view: its berries as they are
    f = fuse([v0])
    np.testing.assert_array_equal(f.centre, v0.centre)
