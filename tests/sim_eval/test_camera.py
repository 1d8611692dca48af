"""The simulated D435: intrinsics, frames, depth model, calibration file, image ground truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from strawpick.geometry import Intrinsics, deproject_pixels, transform_points
from strawpick.runtime.calibration import load_extrinsic
from strawpick.runtime.hardware import Camera
from strawpick.sim_eval import scenario as S
from strawpick.sim_eval.camera import SimCamera, berry_mask, berry_views, sensor_depth
from strawpick.sim_eval.rig import CameraConfig
from strawpick.sim_eval.world import World


@pytest.fixture(scope="module")
def rig() -> tuple[World, SimCamera]:
    scn = S.custom(
        [
            S.Placement(0.0, 0.31, 0.35),
            S.Placement(0.04, 0.31, 0.35, "unripe", 0.025, 0.007, truss=1),
            S.Placement(0.0, 0.345, 0.355, truss=2),  # behind berry 0, seen from the camera
        ]
    )
    world = World(scn)
    return world, SimCamera(world, np.random.default_rng(1))


def test_frame_format_and_intrinsics(rig: tuple[World, SimCamera]) -> None:
    world, cam = rig
    assert isinstance(cam, Camera)
    assert cam.intrinsics == Intrinsics.from_fov(640, 480, 69.0, 42.0)
    frame = cam.grab()
    assert frame.color.shape == (480, 640, 3) and frame.color.dtype == np.uint8
    assert frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    assert frame.timestamp == world.time
    valid = frame.depth[frame.depth > 0]
    assert valid.min() > 0.1 and valid.max() < 3.0


def test_berry_pixels_deproject_onto_the_berry(
    tmp_path: Path, rig: tuple[World, SimCamera]
) -> None:
    """The calibration file, intrinsics and depth agree with the berry's true position."""
    world, cam = rig
    path = cam.save_calibration(tmp_path / "extrinsic.yaml")
    camera_to_arm = load_extrinsic(path)
    np.testing.assert_allclose(camera_to_arm, cam.camera_to_arm, atol=1e-12)
    _, depth = cam.render()
    mask = berry_mask(world, cam.render_segmentation(), 0)
    v, u = np.nonzero(mask)
    points = deproject_pixels(np.stack([u + 0.5, v + 0.5], 1), depth[v, u], cam.intrinsics)
    arm = transform_points(camera_to_arm, points)
    box = world.berry_box(0)
    lo, hi = box.center - box.size / 2 - 1e-3, box.center + box.size / 2 + 1e-3
    assert np.mean(np.all((arm >= lo) & (arm <= hi), axis=1)) > 0.99


def test_projected_outline_matches_the_rendered_mask(rig: tuple[World, SimCamera]) -> None:
    world, cam = rig
    views = {v.berry: v for v in berry_views(world, cam.render_segmentation(), cam.intrinsics)}
    for b in (0, 1):  # unoccluded: the projected box is the mask's box (tips round off < 1.5 px)
        assert views[b].occlusion < 0.15
        np.testing.assert_allclose(views[b].visible_xyxy, views[b].projected_xyxy, atol=1.5)
    assert views[2].occlusion > 0.5  # hidden behind berry 0, still reported
    assert views[2].projected_xyxy is not None


def test_depth_noise_grows_with_distance_and_holes() -> None:
    cfg = CameraConfig()
    rng = np.random.default_rng(0)
    grey = np.full((100, 100, 3), 128, np.uint8)
    sigma = {}
    for z in (0.3, 0.6):
        depth = sensor_depth(np.full((100, 100), z, np.float32), grey, cfg, rng)
        assert np.all(depth > 0)
        sigma[z] = float(np.std(depth - z))
    assert 0.001 <= sigma[0.3] <= 0.002  # the paper's 1-2 mm at 0.3 m
    assert sigma[0.6] == pytest.approx(4 * sigma[0.3], rel=0.1)
    step = np.full((100, 100), 0.3, np.float32)
    step[:, 50:] = 0.6
    dark = grey.copy()
    dark[:20] = 5
    holes = sensor_depth(step, dark, cfg, rng) == 0
    assert holes[20:, 49:51].mean() > 0.3 and holes[20:, 10:40].mean() == 0  # depth edge
    assert holes[:20, :40].mean() > 0.5  # dark surface
    far = sensor_depth(np.full((4, 4), 5.0, np.float32), grey[:4, :4], cfg, rng)
    assert np.all(far == 0)


def test_camera_pose_is_configurable() -> None:
    cfg = CameraConfig(position=(0.05, 0.0, 0.2), look_at=(0.05, 0.3, 0.3))
    t = cfg.camera_to_arm
    np.testing.assert_allclose(t[:3, 3], [0.05, 0.0, 0.2])
    forward = t[:3, 2]
    np.testing.assert_allclose(forward, np.array([0, 0.3, 0.1]) / np.hypot(0.3, 0.1))
    assert t[2, 1] < 0  # optical y points down in the arm frame
    with pytest.raises(ValueError, match="look_at"):
        CameraConfig(look_at=(0.0, 0.0, 0.25))
