"""The simulated SCARA arm, ring gripper and clock: the runtime's Arm, Gripper, Clock protocols.

Commands are non-blocking, as on the robot: they set a goal, and the motion happens while the
caller sleeps on :class:`SimClock` (which steps the physics). Each physics step the arm's
limited-velocity reference generator moves a joint reference toward the goal with the
ScaraConfig speed and acceleration limits (a trapezoidal profile per axis, re-planned online so
that a new command may interrupt a motion); MuJoCo position servos with velocity feed-forward
track that reference. The gripper ramps its fingers in ``close_time`` and cuts, when closing,
every peduncle that crosses the cutter plane inside the ring.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from strawpick.runtime.control.kinematics import within_limits
from strawpick.runtime.hardware import GripperState, JointState, Robot
from strawpick.runtime.safety import guarded_robot

if TYPE_CHECKING:
    from strawpick.sim_eval.world import World

POSITION_TOL = 1e-4  # rad / m: a motion is done when the reference is at the goal and joints
VELOCITY_TOL = 2e-3  # rad/s / m/s: ... have settled below these


class SimClock:
    """Simulation time; ``sleep`` steps the physics for that long."""

    def __init__(self, world: World) -> None:
        self.world = world

    def now(self) -> float:
        return self.world.time

    def sleep(self, seconds: float) -> None:
        if seconds < 0:
            raise ValueError(f"SimClock.sleep: negative duration {seconds}")
        self.world.run(seconds)


class SimArm:
    """The SCARA arm in the simulator (implements :class:`strawpick.runtime.hardware.Arm`).

    The reference generator runs every physics step on plain floats (three axes are cheaper
    than numpy calls) and only while a command is in progress: at rest on its reference it
    returns at once and the servos hold the last command."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.cfg = world.cfg.scara
        m = world.model
        kp = m.actuator_gainprm[world.arm_act, 0]
        kv = -m.actuator_biasprm[world.arm_act, 2]
        self._feed_forward: list[float] = (kv / kp).tolist()
        self._ref: list[float] = world.arm_q().tolist()
        self._vref = [0.0, 0.0, 0.0]
        self._goal: list[float] | None = None
        self._vcmd = [0.0, 0.0, 0.0]
        self._vmax: list[float] = self.cfg.speed.tolist()
        self._amax: list[float] = np.array(self.cfg.max_accel, dtype=np.float64).tolist()
        self._lo, self._hi = self.cfg.lower.tolist(), self.cfg.upper.tolist()
        self._active = True  # a command may be in progress: _control checks whether it is
        self._dt = world.timestep  # fixed when the model is built
        self._ctrl = world.data.ctrl
        self._act: list[int] = world.arm_act.tolist()
        world.hooks.append(self._control)

    def joints(self) -> JointState:
        d = self.world.data
        return JointState(
            d.qpos[self.world.arm_qpos].copy(), d.qvel[self.world.arm_dof].copy(), self.world.time
        )

    def command_velocity(self, qd: np.ndarray) -> None:
        qd = np.asarray(qd, dtype=np.float64).reshape(3)
        if not np.all(np.isfinite(qd)):
            raise ValueError(f"SimArm.command_velocity: non-finite velocity {qd.tolist()}")
        self._goal = None
        vmax = self.cfg.speed.copy()
        self._vmax = vmax.tolist()
        self._vcmd = np.clip(qd, -vmax, vmax).tolist()
        self._active = True

    def move_joints(self, q: np.ndarray, speed_scale: float = 1.0) -> None:
        q = np.asarray(q, dtype=np.float64).reshape(3)
        if not within_limits(self.cfg, q, tol=1e-6):
            raise ValueError(
                f"SimArm.move_joints: {np.round(q, 5).tolist()} is outside the joint limits "
                f"{self.cfg.lower.tolist()} .. {self.cfg.upper.tolist()}"
            )
        if not 0.0 < speed_scale <= 1.0:
            raise ValueError(
                f"SimArm.move_joints: speed_scale must be in (0, 1], got {speed_scale}"
            )
        self._goal = np.clip(q, self.cfg.lower, self.cfg.upper).tolist()
        self._vmax = (self.cfg.speed * speed_scale).tolist()
        self._vcmd = [0.0, 0.0, 0.0]
        self._active = True

    def is_moving(self) -> bool:
        qd = self.world.data.qvel[self.world.arm_dof]
        if any(self._vref) or np.any(np.abs(qd) > VELOCITY_TOL):
            return True
        if self._goal is not None:
            return bool(np.any(np.abs(self.world.arm_q() - self._goal) > POSITION_TOL * 10))
        return False

    def stop(self) -> None:
        """Decelerate every axis to rest at the acceleration limit and hold there."""
        self._goal = None
        self._vcmd = [0.0, 0.0, 0.0]
        self._active = True

    def _control(self, world: World) -> None:
        if not self._active:
            return
        ref, vref, goal, vcmd = self._ref, self._vref, self._goal, self._vcmd
        held = not any(vcmd) if goal is None else ref == goal
        if held and not any(vref):
            self._active = False  # at rest on the reference: the servo holds the last command
            return
        dt, lo, hi, vmax, amax = self._dt, self._lo, self._hi, self._vmax, self._amax
        ctrl, act, ff = self._ctrl, self._act, self._feed_forward
        for i in range(3):
            r = ref[i]
            if (
                not vref[i]
                and (not vcmd[i] if goal is None else r == goal[i])
                and ctrl[act[i]] == r
            ):
                continue  # an axis at rest where it is held: its step would change nothing
            ref[i], vref[i] = _axis_step(
                r,
                vref[i],
                None if goal is None else goal[i],
                vcmd[i],
                vmax[i],
                amax[i],
                dt,
                lo[i],
                hi[i],
            )
            ctrl[act[i]] = ref[i] + ff[i] * vref[i]


def _axis_step(
    ref: float,
    vref: float,
    goal: float | None,
    vcmd: float,
    vmax: float,
    amax: float,
    dt: float,
    lo: float,
    hi: float,
) -> tuple[float, float]:
    """One control step of one axis' reference: toward ``goal`` on a trapezoidal profile
    (re-planned every step), or toward the held velocity ``vcmd``; acceleration-limited."""
    if goal is not None:
        err = goal - ref
        v_des = math.copysign(min(vmax, math.sqrt(2.0 * amax * abs(err))), err)
    else:
        v_des = vcmd
    vref += min(max(v_des - vref, -amax * dt), amax * dt)
    new = ref + vref * dt
    slow = abs(vref) <= 2 * amax * dt + 1e-12
    if goal is not None and slow and ((goal - new) * (goal - ref) <= 0 or abs(goal - new) < 1e-9):
        new, vref = goal, 0.0  # arrived (or would overshoot): land on the goal and stop
    if new <= lo or new >= hi:
        return min(max(new, lo), hi), 0.0
    return new, vref


class SimGripper:
    """The ring gripper (implements :class:`strawpick.runtime.hardware.Gripper`)."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.cfg = world.cfg.gripper
        g = self.cfg
        self._target = g.tilt(g.closed_radius)
        self._cmd = float(world.data.ctrl[world.finger_act[0]])
        self._rate = (g.tilt(g.closed_radius) - g.tilt(g.wide_radius)) / g.close_time
        self._closing_from: float | None = None
        self._dt = world.timestep  # fixed when the model is built
        act = world.finger_act
        consecutive = bool(np.all(np.diff(act) == 1))
        self._act: slice | np.ndarray = slice(int(act[0]), int(act[-1]) + 1) if consecutive else act
        world.hooks.append(self._control)

    def open(self, wide: bool = False) -> None:
        self._target = self.cfg.tilt(self.cfg.wide_radius if wide else self.cfg.r_gri)
        self._closing_from = None

    def close(self) -> None:
        self._target = self.cfg.tilt(self.cfg.closed_radius)
        self._closing_from = self.world.ring_radius()

    def state(self) -> GripperState:
        w = self.world
        radius = w.ring_radius()
        closed = radius <= self.cfg.closed_radius + 0.002
        berry_inside, passed_cutter = w.cavity_sensors()
        return GripperState(
            opening_radius=0.0 if closed else radius,
            berry_inside=berry_inside,
            passed_cutter=passed_cutter,
            busy=self._busy(),
            timestamp=w.time,
        )

    def _busy(self) -> bool:
        actual = float(np.mean(self.world.data.qpos[self.world.finger_qpos]))
        return abs(self._cmd - self._target) > 1e-9 or abs(actual - self._target) > 0.05

    def _control(self, world: World) -> None:
        if self._cmd == self._target and self._closing_from is None:
            return
        step = self._rate * self._dt
        self._cmd += min(max(self._target - self._cmd, -step), step)
        world.data.ctrl[self._act] = self._cmd
        if self._closing_from is not None:
            self._cut(world, self._closing_from)

    def _cut(self, world: World, closing_from: float) -> None:
        """Cut the peduncles the closing fingers reach (those inside ``closing_from``, the ring
        at close())."""
        ring = world.ring_radius()
        fully = ring <= self.cfg.closed_radius + 0.002
        for b in world.berry_ids:
            if world.is_cut(b):
                continue
            crossing = world.peduncle_crossing(b)
            if crossing is None or crossing >= closing_from:
                continue
            if fully or ring <= crossing + 0.002:  # clear radius: inner surfaces
                world.cut(b)
        if fully:
            self._closing_from = None


def sim_robot(world: World, seed: int = 0, period: float = 0.02) -> Robot:
    """The four device handles on ``world`` plus the camera -> arm extrinsic; the arm sits
    behind a :class:`~strawpick.runtime.safety.GuardedArm` with the world's limits and the
    control period ``period`` [s] (the picking config's ``control.dt``)."""
    from strawpick.sim_eval.camera import SimCamera

    camera = SimCamera(world, np.random.default_rng(seed))
    robot = Robot(
        SimArm(world), SimGripper(world), camera, SimClock(world), world.cfg.camera.camera_to_arm
    )
    return guarded_robot(robot, world.cfg.scara, period)
