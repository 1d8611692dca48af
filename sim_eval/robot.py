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

from typing import TYPE_CHECKING

import numpy as np

from strawpick.runtime.control.kinematics import within_limits
from strawpick.runtime.hardware import GripperState, JointState, Robot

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
    """The SCARA arm in the simulator (implements :class:`strawpick.runtime.hardware.Arm`)."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.cfg = world.cfg.scara
        m = world.model
        kp = m.actuator_gainprm[world.arm_act, 0]
        kv = -m.actuator_biasprm[world.arm_act, 2]
        self._feed_forward = kv / kp
        self._ref = world.arm_q()
        self._vref = np.zeros(3)
        self._goal: np.ndarray | None = None
        self._vcmd = np.zeros(3)
        self._vmax = self.cfg.speed.copy()
        self._amax = np.array(self.cfg.max_accel, dtype=np.float64)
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
        self._vmax = self.cfg.speed.copy()
        self._vcmd = np.clip(qd, -self._vmax, self._vmax)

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
        self._goal = np.clip(q, self.cfg.lower, self.cfg.upper)
        self._vmax = self.cfg.speed * speed_scale
        self._vcmd = np.zeros(3)

    def is_moving(self) -> bool:
        qd = self.world.data.qvel[self.world.arm_dof]
        if np.any(np.abs(self._vref) > 0) or np.any(np.abs(qd) > VELOCITY_TOL):
            return True
        if self._goal is not None:
            return bool(np.any(np.abs(self.world.arm_q() - self._goal) > POSITION_TOL * 10))
        return False

    def stop(self) -> None:
        """Decelerate every axis to rest at the acceleration limit and hold there."""
        self._goal = None
        self._vcmd = np.zeros(3)

    def _control(self, world: World) -> None:
        dt = world.timestep
        if self._goal is not None:
            err = self._goal - self._ref
            v_des = np.sign(err) * np.minimum(self._vmax, np.sqrt(2 * self._amax * np.abs(err)))
        else:
            v_des = self._vcmd
        self._vref += np.clip(v_des - self._vref, -self._amax * dt, self._amax * dt)
        new_ref = self._ref + self._vref * dt
        if self._goal is not None:
            # arrived (or would overshoot): land on the goal and stop that axis
            done = (np.sign(self._goal - new_ref) != np.sign(self._goal - self._ref)) | (
                np.abs(self._goal - new_ref) < 1e-9
            )
            done &= np.abs(self._vref) <= self._amax * dt * 2 + 1e-12
            new_ref = np.where(done, self._goal, new_ref)
            self._vref = np.where(done, 0.0, self._vref)
        lo, hi = self.cfg.lower, self.cfg.upper
        at_limit = (new_ref <= lo) | (new_ref >= hi)
        self._vref = np.where(at_limit, 0.0, self._vref)
        self._ref = np.clip(new_ref, lo, hi)
        world.data.ctrl[world.arm_act] = self._ref + self._feed_forward * self._vref


class SimGripper:
    """The ring gripper (implements :class:`strawpick.runtime.hardware.Gripper`)."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.cfg = world.cfg.gripper
        g = self.cfg
        self._target = g.tilt(g.closed_radius)
        self._cmd = float(world.data.ctrl[world.finger_act[0]])
        self._rate = (g.tilt(g.closed_radius) - g.tilt(g.r_wide)) / g.close_time
        self._closing_from: float | None = None
        world.hooks.append(self._control)

    def open(self, wide: bool = False) -> None:
        self._target = self.cfg.tilt(self.cfg.r_wide if wide else self.cfg.r_gri)
        self._closing_from = None

    def close(self) -> None:
        self._target = self.cfg.tilt(self.cfg.closed_radius)
        self._closing_from = self.world.ring_radius()

    def state(self) -> GripperState:
        w = self.world
        radius = w.ring_radius()
        closed = radius <= self.cfg.closed_radius + 0.002
        return GripperState(
            opening_radius=0.0 if closed else radius,
            berry_inside=any(w.in_cavity(b) for b in w.berry_ids),
            passed_cutter=any(w.passed_cutter(b) for b in w.berry_ids),
            busy=self._busy(),
            timestamp=w.time,
        )

    def _busy(self) -> bool:
        actual = float(np.mean(self.world.data.qpos[self.world.finger_qpos]))
        return abs(self._cmd - self._target) > 1e-9 or abs(actual - self._target) > 0.05

    def _control(self, world: World) -> None:
        step = self._rate * world.timestep
        self._cmd += float(np.clip(self._target - self._cmd, -step, step))
        world.data.ctrl[world.finger_act] = self._cmd
        if self._closing_from is not None:
            self._cut(world)

    def _cut(self, world: World) -> None:
        """Cut the peduncles the closing fingers reach (those inside the ring at close())."""
        ring = world.ring_radius()
        fully = ring <= self.cfg.closed_radius + 0.002
        for b in world.berry_ids:
            if world.is_cut(b):
                continue
            crossing = world.peduncle_crossing(b)
            if crossing is None or crossing >= self._closing_from:  # type: ignore[operator]
                continue
            if fully or ring <= crossing + self.cfg.finger_radius + 0.002:
                world.cut(b)
        if fully:
            self._closing_from = None


def sim_robot(world: World, seed: int = 0) -> Robot:
    """The four device handles on ``world`` plus the camera -> arm extrinsic."""
    from strawpick.sim_eval.camera import SimCamera

    camera = SimCamera(world, np.random.default_rng(seed))
    return Robot(
        SimArm(world), SimGripper(world), camera, SimClock(world), world.cfg.camera.camera_to_arm
    )
