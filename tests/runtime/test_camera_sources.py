"""``strawpick perceive --source``: the cameras of the CLI's source table."""

from __future__ import annotations

import numpy as np
import pytest

from strawpick.cli import CAMERA_SOURCES, load_target, main
from strawpick.errors import StrawpickError


def test_every_source_names_a_function():
    assert [s.name for s in CAMERA_SOURCES] == ["realsense", "recording", "sim"]
    for source in CAMERA_SOURCES:
        if source.name == "sim":
            pytest.importorskip("mujoco")
        assert callable(load_target(source.target, "perceive", source.extra))


def test_an_unknown_source_lists_the_table(capsys):
    assert main(["perceive", "--source", "nope", "--frames", "1"]) == 2
    err = capsys.readouterr().err
    assert "strawpick perceive: error: unknown --source 'nope' (realsense, recording, sim)" in err


def test_a_recording_needs_its_folder(capsys):
    assert main(["perceive", "--source", "recording", "--frames", "1"]) == 2
    assert "needs the folder: recording DIR" in capsys.readouterr().err


def test_a_missing_package_names_the_extra():
    with pytest.raises(
        StrawpickError,
        match=r"needs the package 'no_such_pkg' \(pip install 'strawpick\[sim\]'\)",
    ):
        load_target("no_such_pkg.camera:open", "perceive --source x", "sim")


def test_the_sim_source_steps_the_world_per_grab():
    pytest.importorskip("mujoco")
    from strawpick.sim_eval.perceive_source import open_sim_camera

    camera, extrinsic = open_sim_camera(["cluster", "3"])
    try:
        t0 = camera.world.data.time
        frame = camera.grab()
        assert camera.world.data.time == pytest.approx(
            t0 + 1 / 30, abs=camera.world.model.opt.timestep
        )
        assert frame.color.shape == (480, 640, 3)
        assert extrinsic.shape == (4, 4)
    finally:
        camera.close()


def test_the_second_sim_camera_renders_the_first_ones_world():
    pytest.importorskip("mujoco")
    from strawpick.errors import UsageError
    from strawpick.sim_eval.perceive_source import open_sim_camera
    from strawpick.sim_eval.rig import second_camera

    with pytest.raises(UsageError, match="not opened"):
        open_sim_camera(["top", "77", "2"])
    first, e1 = open_sim_camera(["cluster", "4"])
    second, e2 = open_sim_camera(["cluster", "4", "2"])
    try:
        np.testing.assert_allclose(e2, second_camera().camera_to_arm)
        assert not np.allclose(e1, e2)
        t0 = first.world.data.time
        first.grab()
        frame = second.grab()  # renders the instant the first grab left, without stepping
        assert first.world.data.time == pytest.approx(t0 + 1 / 30, abs=0.005)
        assert frame.timestamp == first.world.time
        assert second.camera.world is first.world
    finally:
        first.close()
        second.close()


def test_perceive_fuses_a_second_sim_camera(tmp_path, capsys):
    pytest.importorskip("mujoco")
    import json

    from strawpick.runtime.zoo import DETECTOR, shipped

    try:
        shipped(DETECTOR)
    except StrawpickError:
        pytest.skip("no shipped detector")
    out = tmp_path / "p"
    args = ["perceive", "--source", "sim", "cluster", "3", "--frames", "2", "--out"]
    assert main([*args, str(out / "one")]) == 0
    assert main([*args, str(out / "two"), "--second-source", "sim", "cluster", "3", "2"]) == 0
    one, two = (
        [json.loads(line) for line in (out / k / "snapshots.jsonl").read_text().splitlines()]
        for k in ("one", "two")
    )
    assert len(one) == len(two) == 2
    # the second view adds berries the first camera does not see (never fewer)
    assert len(two[-1]["berries"]) >= len(one[-1]["berries"]) > 0
