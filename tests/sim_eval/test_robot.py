"""The simulated arm, gripper and clock: protocols, limits, FK agreement, pushing and cutting."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from strawpick.runtime.control.kinematics import forward, inverse
from strawpick.runtime.hardware import Arm, Clock, Gripper
from strawpick.sim_eval import scenario as S
from strawpick.sim_eval.robot import SimArm, SimClock, SimGripper
from strawpick.sim_eval.world import World


def _rig(scn: S.Scenario) -> tuple[World, SimArm, SimGripper, SimClock]:
    world = World(scn)
    return world, SimArm(world), SimGripper(world), SimClock(world)


def _wait(arm: SimArm, clock: SimClock, limit: float = 10.0) -> None:
    start = clock.now()
    while arm.is_moving():
        clock.sleep(0.02)
        assert clock.now() - start < limit, "motion did not finish"


def _go(arm: SimArm, clock: SimClock, point: np.ndarray, speed: float = 1.0) -> None:
    arm.move_joints(inverse(arm.cfg, point, near=arm.joints().q), speed)
    _wait(arm, clock)


def _far() -> S.Scenario:
    """One berry far from the arm's test motions."""
    return S.custom([S.Placement(0.3, 0.33, 0.36)])


def test_implements_the_runtime_protocols() -> None:
    world, arm, gripper, clock = _rig(_far())
    assert isinstance(arm, Arm) and isinstance(gripper, Gripper) and isinstance(clock, Clock)
    t0 = clock.now()
    clock.sleep(0.1)
    assert clock.now() == pytest.approx(t0 + 0.1)
    with pytest.raises(ValueError, match="outside the joint limits"):
        arm.move_joints(np.array([0.0, 0.0, 0.9]))
    with pytest.raises(ValueError, match="speed_scale"):
        arm.move_joints(arm.joints().q, 0.0)


def test_commanded_joints_are_reached_and_tip_agrees_with_kinematics() -> None:
    world, arm, _, clock = _rig(_far())
    rng = np.random.default_rng(0)
    speed = arm.cfg.speed
    for _ in range(3):
        goal = np.array([rng.uniform(0.3, 1.2), rng.uniform(0.3, 2.2), rng.uniform(0.02, 0.2)])
        arm.move_joints(goal)
        peak = np.zeros(3)
        while arm.is_moving():
            clock.sleep(0.01)
            peak = np.maximum(peak, np.abs(arm.joints().qd))
        q = arm.joints().q
        np.testing.assert_allclose(q, goal, atol=1e-3)
        assert np.linalg.norm(world.tip() - forward(arm.cfg, q)) < 1e-3
        assert np.all(peak <= speed * 1.1)  # the speed limit holds (servo overshoot < 10 %)


def test_velocity_command_is_held_then_stopped() -> None:
    world, arm, _, clock = _rig(_far())
    arm.command_velocity(np.array([0.2, 0.0, 0.05]))
    clock.sleep(0.5)
    q0 = arm.joints().q
    clock.sleep(0.5)
    np.testing.assert_allclose((arm.joints().q - q0) / 0.5, [0.2, 0.0, 0.05], atol=5e-3)
    arm.stop()
    clock.sleep(0.5)
    assert not arm.is_moving()


def test_closed_gripper_pushes_an_obstacle_its_truss_follows_another_truss_stays() -> None:
    obstacle = S.Placement(0.0, 0.31, 0.34, truss=0)
    sibling = S.Placement(0.06, 0.31, 0.34, truss=0)
    other = S.Placement(-0.09, 0.31, 0.34, truss=1)
    world, arm, gripper, clock = _rig(S.custom([obstacle, sibling, other]))
    assert gripper.state().opening_radius == 0.0
    level = world.berry_center(0) + np.array([0.0, 0.0, 0.015])  # the closed cone at its centre
    _go(arm, clock, level + np.array([0.0, -0.05, -0.10]))
    _go(arm, clock, level + np.array([0.0, -0.05, 0.0]))
    before = {b: world.berry_center(b) for b in (0, 1, 2)}
    arm.move_joints(inverse(arm.cfg, level + np.array([0.0, 0.01, 0.0]), arm.joints().q), 0.3)
    touched, moved, berry_contact = False, np.zeros(3), False
    while arm.is_moving():  # push away from the camera, across the row
        clock.sleep(0.01)
        touched |= "gripper" in world.contacts(0)
        berry_contact |= "berry1" in world.contacts(0)
        now = [float(np.linalg.norm(world.berry_center(b) - before[b])) for b in (0, 1, 2)]
        moved = np.maximum(moved, now)
    assert touched and not berry_contact
    assert moved[0] > 0.015  # pushed aside
    assert moved[1] > 0.001  # the truss carries the push to its other berry
    assert moved[2] < 5e-4  # a berry on another truss stays put
    assert not world.is_cut(0)


def test_closing_around_a_peduncle_above_the_cutter_cuts_only_that_berry() -> None:
    target = S.Placement(0.0, 0.30, 0.33, peduncle=0.07)
    neighbour = S.Placement(0.045, 0.30, 0.33, "unripe", 0.025, 0.007, peduncle=0.07)
    world, arm, gripper, clock = _rig(S.custom([target, neighbour]))
    bottom = world.berry_box(0).bottom_center
    _go(arm, clock, bottom - np.array([0.0, 0.0, 0.03]))
    gripper.open()
    clock.sleep(0.5)
    assert gripper.state().opening_radius == pytest.approx(gripper.cfg.r_gri, abs=1e-3)
    calyx_z = world.berry_pose(0)[0][2]
    top = bottom.copy()
    top[2] = calyx_z - gripper.cfg.cutter_z + 0.012  # cutter plane 12 mm above the calyx
    arm.move_joints(inverse(arm.cfg, top, arm.joints().q), 0.5)
    inside_seen, readings = False, set()
    while arm.is_moving():
        clock.sleep(0.02)
        inside_seen |= gripper.state().berry_inside
        # the sensors read at once are the per-berry checks, whatever the berry's depth
        sensors = world.cavity_sensors()
        each = (
            world.in_cavity(0) or world.in_cavity(1),
            world.passed_cutter(0) or world.passed_cutter(1),
        )
        assert sensors == each
        readings.add(sensors)
    assert {(False, False), (True, False), (True, True)} <= readings
    state = gripper.state()
    assert inside_seen and state.berry_inside and state.passed_cutter
    assert world.in_cavity(0) and not world.in_cavity(1)
    gripper.close()
    clock.sleep(0.05)
    assert gripper.state().busy
    while gripper.state().busy:
        clock.sleep(0.02)
    assert world.is_cut(0) and not world.is_cut(1)
    _go(arm, clock, top - np.array([0.0, 0.0, 0.03]))  # move down to detach
    clock.sleep(0.3)
    assert world.in_cavity(0)  # the cut berry rides in the gripper
    assert world.berry_box(0).top_z < calyx_z - 0.02
    assert world.berry_box(1).top_z == pytest.approx(calyx_z, abs=0.01)  # still on the plant


def test_closing_with_the_berry_below_the_cutter_cuts_nothing() -> None:
    world, arm, gripper, clock = _rig(S.custom([S.Placement(0.0, 0.30, 0.33)]))
    bottom = world.berry_box(0).bottom_center
    _go(arm, clock, bottom - np.array([0.0, 0.0, 0.03]))
    gripper.open()
    clock.sleep(0.4)
    _go(arm, clock, bottom + np.array([0.0, 0.0, 0.01]), 0.5)  # only the tip in the ring
    assert not gripper.state().passed_cutter
    gripper.close()
    clock.sleep(0.6)
    assert not world.is_cut(0)


def test_wide_opening_and_the_assembled_robot() -> None:
    from strawpick.runtime.hardware import Camera, Robot
    from strawpick.sim_eval.robot import sim_robot

    world = World(_far())
    robot = sim_robot(world)
    assert isinstance(robot, Robot) and isinstance(robot.camera, Camera)
    assert robot.camera_to_arm.shape == (4, 4)
    robot.gripper.open(wide=True)
    robot.clock.sleep(0.5)
    state = robot.gripper.state()
    assert state.opening_radius == pytest.approx(robot.gripper.cfg.wide_radius, abs=1e-3)
    assert not state.busy and not state.berry_inside
    robot.gripper.close()
    robot.clock.sleep(0.5)
    assert robot.gripper.state().opening_radius == 0.0
    robot.camera.close()


def test_a_sibling_pedicel_pushed_aside_by_the_fingers_is_neither_cut_nor_clamped() -> None:
    # two berries 40 mm apart on one truss, pedicels meeting 70 mm above them: the rising ring
    # pushes the sibling's pedicel outward (a contact on the fingers' outside, not a clamp)
    target = S.Placement(0.0, 0.30, 0.33, peduncle=0.07)
    sibling = S.Placement(0.04, 0.30, 0.33, peduncle=0.07)
    world, arm, gripper, clock = _rig(S.custom([target, sibling]))
    bottom = world.berry_box(0).bottom_center
    _go(arm, clock, bottom - np.array([0.0, 0.0, 0.03]))
    gripper.open()
    clock.sleep(0.5)
    top = bottom.copy()
    top[2] = world.berry_pose(0)[0][2] - gripper.cfg.cutter_z + 0.012
    _go(arm, clock, top, 0.5)
    assert world.clamped_pedicels() == set()
    gripper.close()
    while gripper.state().busy:
        clock.sleep(0.02)
    assert world.is_cut(0) and not world.is_cut(1)
    assert world.clamped_pedicels() == set()
    crossing = world.peduncle_crossing(1)
    assert crossing is not None and crossing > gripper.cfg.r_wide  # measured 41.6 mm


def _pedicel_contacts(world: World) -> list[tuple[int, np.ndarray]]:
    """(berry, contact point) of every pedicel-gripper contact now."""
    d, out = world.data, []
    for i in range(d.ncon):
        g1, g2 = int(d.contact[i].geom1), int(d.contact[i].geom2)
        for ped, other in ((g1, g2), (g2, g1)):
            if ped in world._ped_geom and other in world._gripper_geoms:
                out.append((world._ped_geom[ped], d.contact[i].pos.copy()))
    return out


def _node_between_two_berries() -> tuple[World, SimArm, SimClock, np.ndarray]:
    """Two berries 120 mm apart on one truss whose node hangs 40 mm above them, midway: the
    pedicels slope 45 deg or more, so fingers under the node meet them from the side."""
    left = S.Placement(-0.06, 0.30, 0.36, peduncle=0.04)
    right = S.Placement(0.06, 0.30, 0.36, peduncle=0.04)
    world, arm, _, clock = _rig(S.custom([left, right]))
    return world, arm, clock, world.data.xpos[world._ped[0][0]].copy()


def _fingers(world: World, radius: float, clock: SimClock, wait: float) -> None:
    """Drive the fingers to a clear radius without the cutter (no SimGripper hook)."""
    world.data.ctrl[world.finger_act] = world.cfg.gripper.tilt(radius)
    clock.sleep(wait)


def test_pedicels_draped_over_the_closed_fingers_are_not_clamped() -> None:
    # the closed cone rises under the node: both pedicels rest on the finger tops from outside
    world, arm, clock, node = _node_between_two_berries()
    g = world.cfg.gripper
    assert world.ring_radius() == pytest.approx(g.closed_radius, abs=1e-4)
    cutter = world.berry_pose(0)[0][2] + 0.019  # cutter plane 19 mm above the calyces
    _go(arm, clock, np.array([node[0], node[1], cutter - g.cutter_z - 0.03]))
    _go(arm, clock, np.array([node[0], node[1], cutter - g.cutter_z]), 0.3)
    clock.sleep(0.3)
    contacts = _pedicel_contacts(world)
    assert {b for b, _ in contacts} == {0, 1}
    tip = world.tip()
    for _, pos in contacts:  # what the old hinge-circle test took for a pinch
        assert np.hypot(*(pos[:2] - tip[:2])) < g.r_wide - g.finger_radius
        assert pos[2] > tip[2] + g.cutter_z
        assert not world.enclosed(pos)
    assert world.clamped_pedicels() == set()


def test_pedicels_inside_the_ring_when_it_closes_are_clamped() -> None:
    # the open ring rises around the node, so both pedicels run down between the fingers;
    # closing (without the cutter) catches them
    world, arm, clock, node = _node_between_two_berries()
    g = world.cfg.gripper
    _fingers(world, g.r_gri, clock, 0.4)
    cutter = world.berry_pose(0)[0][2] + 0.024
    _go(arm, clock, np.array([node[0], node[1], cutter - g.cutter_z - 0.03]))
    _go(arm, clock, np.array([node[0], node[1], cutter - g.cutter_z]), 0.3)
    clock.sleep(0.3)
    assert world.enclosed(node) and world.clamped_pedicels() == set()  # not touched yet
    _fingers(world, g.closed_radius, clock, 0.6)
    contacts = _pedicel_contacts(world)
    assert {b for b, _ in contacts} == {0, 1}
    assert any(world.enclosed(pos) for _, pos in contacts)  # on the fingers' inner surfaces
    assert world.clamped_pedicels() == {0, 1}
    assert not world.is_cut(0) and not world.is_cut(1)


def _place_tip(world: World, point: np.ndarray) -> None:
    """Put the tip at ``point`` at once (no physics step): a geometric construction."""
    q = inverse(world.cfg.scara, point, near=world.arm_q())
    world.data.qpos[world.arm_qpos] = q
    mujoco.mj_forward(world.model, world.data)


def test_a_berry_beside_the_closed_fingers_is_not_in_the_gripper() -> None:
    world = World(S.custom([S.Placement(0.0, 0.33, 0.36)]))
    g, c = world.cfg.gripper, world.berry_center(0)
    # 24 mm off the axis, 20 mm above the cutter plane: against the closed cone's outside
    # (its centre line is 11.8 mm off the axis there), as the smoke suite's siblings rest
    _place_tip(world, c + np.array([-0.024, 0.0, -g.cutter_z - 0.020]))
    assert not world.enclosed(c) and not world.in_gripper(0)
    _place_tip(world, c + np.array([-0.010, 0.0, -g.cutter_z + 0.030]))  # in the cavity
    assert world.in_gripper(0)
    _place_tip(world, c + np.array([0.0, 0.0, -g.cutter_z - 0.030]))  # under the tops
    assert world.enclosed(c) and world.in_gripper(0)


def test_the_cutter_reads_the_pedicel_capsule_not_the_chord_to_a_displaced_calyx() -> None:
    # the soft weld lets a calyx hang off its capsule's end; the peduncle is the capsule
    world = World(S.custom([S.Placement(0.0, 0.33, 0.36, peduncle=0.06)]))
    g = world.cfg.gripper
    node = world.data.xpos[world._ped[0][0]].copy()
    calyx = world.berry_pose(0)[0]
    mid = (node + calyx) / 2
    _place_tip(world, np.array([node[0], node[1], mid[2] - g.cutter_z]))
    straight = world.peduncle_crossing(0)
    assert straight is not None and straight < 0.003
    dof = world.model.jnt_qposadr[world.model.joint("berry0").id]
    world.data.qpos[dof : dof + 3] += [0.04, 0.0, -0.01]  # calyx 40 mm aside, weld stretched
    mujoco.mj_forward(world.model, world.data)
    moved = world.berry_pose(0)[0]
    on_chord = node + (node[2] - mid[2]) / (node[2] - moved[2]) * (moved - node)
    assert np.hypot(*(on_chord - node)[:2]) > 0.015  # where the chord node -> calyx crosses
    crossing = world.peduncle_crossing(0)
    assert crossing is not None and crossing == pytest.approx(straight, abs=1e-3)
