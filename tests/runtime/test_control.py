"""Joint-speed commands, reachability, motion prediction, target selection and the config."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from strawpick.config import ConfigError, from_mapping
from strawpick.runtime.control.eyes import predict_center
from strawpick.runtime.control.kinematics import (
    ScaraConfig,
    Unreachable,
    forward,
    inverse_all,
    joint_velocity_command,
    limit_joint_velocity,
    within_limits,
)
from strawpick.runtime.control.selection import candidates, select_target
from strawpick.runtime.picking_config import (
    PickingConfig,
    default_config_path,
    load_picking_config,
)
from strawpick.types import Berry3D, Box3D, Snapshot

CFG = ScaraConfig()
joints = st.tuples(st.floats(-2.6, 2.6), st.floats(-2.6, 2.6), st.floats(0.0, 0.45)).map(np.array)
speeds = st.tuples(*[st.floats(-100.0, 100.0)] * 3).map(np.array)
periods = st.floats(0.001, 0.2)


@given(joints, speeds, periods)
def test_limited_speeds_respect_speed_and_position_limits(q, qd, dt):
    out = limit_joint_velocity(CFG, q, qd, dt)
    assert np.all(np.abs(out) <= CFG.speed + 1e-12)
    assert within_limits(CFG, q + out * dt, tol=1e-9)


# The reachable annulus: the inner radius is set by |theta2| <= 2.6 (r >= 0.1297 m).
@given(joints, speeds, speeds, periods)
def test_acceleration_is_limited_away_from_the_position_limits(q, qd, previous, dt):
    previous = np.clip(previous, -CFG.speed, CFG.speed)
    out = limit_joint_velocity(CFG, q, qd, dt, previous)
    assert np.all(np.abs(out) <= CFG.speed + 1e-12)
    assert within_limits(CFG, q + out * dt, tol=1e-9)
    free = np.all(q + out * dt > CFG.lower + 1e-9) and np.all(q + out * dt < CFG.upper - 1e-9)
    if free:  # the position clip did not act: the change obeys the acceleration limits
        assert np.all(np.abs(out - previous) <= np.array(CFG.max_accel) * dt + 1e-9)


workspace = st.tuples(st.floats(0.135, 0.445), st.floats(-1.4, 1.4), st.floats(0.0, 0.45)).map(
    lambda v: np.array([v[0] * math.cos(v[1]), v[0] * math.sin(v[1]), v[2]])
)


@settings(max_examples=150)
@given(workspace)
def test_fk_of_ik_is_the_point_over_the_workspace(p):
    solutions = inverse_all(CFG, p)
    assert solutions, p
    for q in solutions:
        assert within_limits(CFG, q)
        assert np.allclose(forward(CFG, q), p, atol=1e-9)


@settings(max_examples=30, deadline=None)
@given(joints, workspace, st.floats(0.01, 0.1))
def test_servo_commands_stay_in_limits_and_converge(q0, p, dt):
    q, qd = q0.copy(), np.zeros(3)
    for _ in range(2000):
        qd = joint_velocity_command(CFG, q, p, gain=3.0, dt=dt, previous=qd)
        assert np.all(np.abs(qd) <= CFG.speed + 1e-12)
        q = q + qd * dt
        assert within_limits(CFG, q, tol=1e-9)
        if np.linalg.norm(forward(CFG, q) - p) < 1e-4:
            break
    assert np.linalg.norm(forward(CFG, q) - p) < 1e-4


def test_an_unreachable_point_is_refused():
    with pytest.raises(Unreachable, match=r"point \[0.6, 0.0, 0.2\] is unreachable"):
        joint_velocity_command(CFG, np.array([0.0, 1.0, 0.1]), np.array([0.6, 0.0, 0.2]), 3, 0.02)
    with pytest.raises(Unreachable, match="joint limits"):
        joint_velocity_command(CFG, np.array([0.0, 1.0, 0.1]), np.array([0.3, 0.0, 0.9]), 3, 0.02)


def test_prediction_extrapolates_constant_velocity_and_is_capped():
    times = np.array([0.0, 0.1, 0.2, 0.3])
    centers = np.array([[0.3 + 0.02 * t, 0.05, 0.2] for t in times])
    assert predict_center(times, centers, 0.5, 0.03) == pytest.approx([0.31, 0.05, 0.2])
    assert predict_center(times, centers, 100.0, 0.03) == pytest.approx([0.336, 0.05, 0.2])
    assert predict_center(times[:1], centers[:1], 1.0, 0.03) == pytest.approx(centers[0])


def ripe(track_id, x, y, z, cls="ripe"):
    return Berry3D(Box3D([x, y, z], [0.03, 0.03, 0.04]), cls, track_id=track_id)


def test_target_selection_order_and_filters():
    crowded = ripe(1, 0.30, 0.05, 0.15)  # an unripe berry beside it
    isolated = ripe(2, 0.20, -0.10, 0.25)
    low_isolated = ripe(3, 0.20, 0.15, 0.20)
    out_of_reach = ripe(4, 0.60, 0.0, 0.20)
    untracked = ripe(None, 0.25, 0.0, 0.2)
    unripe = ripe(None, 0.315, 0.05, 0.155, "unripe")
    berries = (crowded, isolated, low_isolated, out_of_reach, untracked, unripe)
    snap = Snapshot(0.0, berries)
    cfg = PickingConfig()
    assert [b.track_id for b in candidates(snap, cfg)] == [3, 2, 1]
    assert select_target(snap, cfg, exclude={3}).track_id == 2
    lowest = from_mapping(PickingConfig, {"selection": "lowest"})
    assert [b.track_id for b in candidates(snap, lowest)] == [1, 3, 2]
    assert select_target(Snapshot(0.0, (unripe,)), cfg) is None


def test_default_config_file_holds_the_papers_values():
    cfg = load_picking_config(default_config_path())
    assert cfg == PickingConfig()
    assert (cfg.gripper.r_gri, cfg.planner.delta, cfg.planner.h_bot) == (0.0175, 0.008, 0.08)
    assert (cfg.control.p0_threshold, cfg.control.p1_threshold) == (0.010, 0.005)
    assert cfg.control.max_rounds_stage2 == 5 and cfg.control.detach_down == 0.03


def test_config_errors_name_the_key():
    with pytest.raises(ConfigError, match=r"r_gri = 17.5 is outside .* \(values are in m\)"):
        from_mapping(PickingConfig, {"gripper": {"r_gri": 17.5}}, "runtime.yaml")
    with pytest.raises(ConfigError, match="unknown key 'stepz'"):
        from_mapping(PickingConfig, {"planner": {"stepz": 0.015}}, "runtime.yaml")
    with pytest.raises(ConfigError, match="'fast' is not one of"):
        from_mapping(PickingConfig, {"method": "fast"}, "runtime.yaml")
    with pytest.raises(ConfigError, match="p1_threshold"):
        from_mapping(PickingConfig, {"control": {"p1_threshold": 0.02}}, "runtime.yaml")
