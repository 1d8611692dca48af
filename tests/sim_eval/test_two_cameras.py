"""The simulated robot's optional second camera: in the world, in the oracle (a berry is
missed only when every view misses it), in the runner and the CLI option."""

from __future__ import annotations

import numpy as np
import pytest

from strawpick.geometry import make_transform
from strawpick.sim_eval.oracle import OraclePerception, TrueBerry
from strawpick.sim_eval.rig import CameraConfig, robot_cameras, second_camera
from strawpick.sim_eval.suites import OracleConfig, load_suite
from strawpick.types import Box3D

from .conftest import CAMERA_TO_ARM, INTRINSICS, FakeClock


def _berry(i, y, x=0.0, cls="ripe"):
    return TrueBerry(i, cls, Box3D([x, y, 0.0], [0.03, 0.03, 0.035]))


def _side_camera():
    """At (0.3, 0.1, 0), looking at (0, 0.4, 0) (45 deg round from the test camera)."""
    z = np.array([-0.3, 0.3, 0.0]) / np.hypot(0.3, 0.3)
    x = np.cross(z, [0.0, 0.0, 1.0])
    return make_transform(np.stack([x, np.cross(z, x), z], axis=1), [0.3, 0.1, 0.0])


def _oracle(truth, cfg, views=(), seed=0):
    return OraclePerception(
        lambda: truth,
        FakeClock(),
        CAMERA_TO_ARM,
        INTRINSICS,
        cfg,
        np.random.default_rng(seed),
        extra_views=[(v, INTRINSICS) for v in views],
    )


def test_a_berry_hidden_from_the_first_camera_is_seen_by_the_second(exact_oracle):
    # berry 1 straight behind berry 0 from the first camera (at the origin, along +y)
    truth = [_berry(0, 0.33), _berry(1, 0.40, cls="unripe")]
    one = _oracle(truth, exact_oracle).snapshot()
    assert [b.cls for b in one.berries] == ["ripe"]
    two = _oracle(truth, exact_oracle, [_side_camera()]).snapshot()
    assert [b.cls for b in two.berries] == ["ripe", "unripe"]
    np.testing.assert_allclose(two.berries[1].box.center, [0.0, 0.40, 0.0], atol=1e-9)
    # its image box is the first camera's (behind berry 0's there)
    b0, b1 = two.berries[0].box_xyxy, two.berries[1].box_xyxy
    assert b0[0] <= b1[0] < b1[2] <= b0[2]


def test_missed_only_when_every_view_misses(exact_oracle):
    from dataclasses import replace

    cfg = replace(exact_oracle, miss_rate=0.5)
    truth = [_berry(0, 0.33, x=0.05)]
    n = 2000
    one = _oracle(truth, cfg, seed=1)
    two = _oracle(truth, cfg, [_side_camera()], seed=1)
    seen1 = np.mean([len(one.snapshot().berries) for _ in range(n)])
    seen2 = np.mean([len(two.snapshot().berries) for _ in range(n)])
    assert seen1 == pytest.approx(0.5, abs=0.04)
    assert seen2 == pytest.approx(0.75, abs=0.04)  # 1 - 0.5 x 0.5, independent views


def test_the_first_view_draws_as_one_camera_does():
    # a second view that is the first camera itself, with misses off: every berry is reported
    # from the first view (ties keep it), with one camera's very noise
    cfg = OracleConfig(miss_rate=0.0, occlusion_miss=0.0, id_switch=0.0)
    truth = [_berry(0, 0.33, x=-0.04), _berry(1, 0.36, x=0.03), _berry(2, 0.3, x=0.1)]
    one = _oracle(truth, cfg, seed=3)
    two = _oracle(truth, cfg, [CAMERA_TO_ARM], seed=3)
    for _ in range(5):
        a, b = one.snapshot().berries, two.snapshot().berries
        assert len(a) == len(b) == 3
        for x, y in zip(a, b, strict=True):
            np.testing.assert_array_equal(x.box.center, y.box.center)
            np.testing.assert_array_equal(x.box.size, y.box.size)
            assert (x.cls, x.score, x.track_id) == (y.cls, y.score, y.track_id)


def test_robot_cameras_and_the_suite_option():
    assert robot_cameras(1) == (CameraConfig(),)
    first, second = robot_cameras(2)
    assert second == second_camera() and second.position != first.position
    assert second.look_at == first.look_at  # both look at the plant's working volume
    axis = lambda c: c.camera_to_arm[:3, 2]  # noqa: E731
    angle = np.degrees(np.arccos(axis(first) @ axis(second)))
    assert 30 < angle < 40
    with pytest.raises(ValueError, match="1 or 2"):
        robot_cameras(3)
    assert load_suite("cluster").cameras == 1  # one camera unless asked


def test_world_has_the_second_camera_only_when_asked():
    pytest.importorskip("mujoco")
    from strawpick.sim_eval.scenario import generate
    from strawpick.sim_eval.world import World, WorldConfig

    scn = generate("cluster", 3)
    one = World(scn, WorldConfig(settle_s=0.0))
    two = World(scn, WorldConfig(settle_s=0.0, extra_cameras=(second_camera(),)))
    assert "d435_2" not in one.xml and one.model.ncam == 1
    assert two.model.ncam == 2
    # the same document but for the one camera line: the physics is that of one camera
    assert [ln for ln in two.xml.splitlines() if "d435_2" not in ln] == one.xml.splitlines()
    cam = two.model.camera("d435_2")
    np.testing.assert_allclose(two.data.cam_xpos[cam.id], second_camera().position, atol=1e-9)


def test_two_camera_episode_runs_and_reports_its_cameras(tmp_path):
    pytest.importorskip("mujoco")
    from strawpick.sim_eval.runner import evaluate

    result = evaluate(
        "smoke",
        ["direct"],
        "oracle",
        tmp_path,
        episodes=1,
        figures=False,
        progress=False,
        cameras=2,
    )
    assert result.crashed == 0
    assert result.report["meta"]["cameras"] == 2
    assert result.records[0]["outcome"]["steps"]
    one = evaluate(
        "smoke",
        ["direct"],
        "oracle",
        tmp_path / "one",
        episodes=1,
        figures=False,
        progress=False,
    )
    assert "cameras" not in one.report["meta"]


def test_the_cameras_option_is_checked(tmp_path, capsys):
    from strawpick.cli import main
    from strawpick.config import ConfigError
    from strawpick.sim_eval.suites import SuiteConfig

    assert SuiteConfig(cameras=2).cameras == 2
    with pytest.raises(ConfigError, match="cameras"):
        SuiteConfig(cameras=3)
    with pytest.raises(SystemExit):
        main(["sim", "eval", "--suite", "smoke", "--cameras", "3", "--out", str(tmp_path)])
    assert "--cameras: invalid choice: 3" in capsys.readouterr().err
