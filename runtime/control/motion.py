"""Motions over the Arm and Gripper protocols: open-loop moves, the closed-loop servo, fingers.

Every motion is checked before it starts: the goal goes through the inverse kinematics first,
and an unreachable goal raises :class:`~strawpick.runtime.control.kinematics.Unreachable` with
nothing commanded. While the arm moves, the gripper's IR sensors are polled every control period
(the paper's "parallel thread"), each change is logged, and what was seen is returned in a
:class:`SensorWatch`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from strawpick.runtime.control.kinematics import (
    ScaraConfig,
    Unreachable,
    forward,
    inverse,
    joint_velocity_command,
)
from strawpick.runtime.control.picklog import PickLog
from strawpick.runtime.hardware import Arm, Clock, Gripper, GripperState
from strawpick.runtime.picking_config import ControlConfig


class MotionTimeout(RuntimeError):
    """A move, a servo or the fingers did not finish in time; the arm was stopped."""


class MotionBlocked(MotionTimeout):
    """A move made no progress (the tip moved less than ``stall_distance`` in ``stall_time``
    while still away from its goal): something, a table or a branch, holds the arm."""


@dataclass
class SensorWatch:
    """What the IR sensors showed at any poll during a motion."""

    berry_inside: bool = False
    passed_cutter: bool = False

    def merge(self, other: SensorWatch) -> SensorWatch:
        return SensorWatch(
            self.berry_inside or other.berry_inside, self.passed_cutter or other.passed_cutter
        )


class Motion:
    """Drives one arm and gripper; ``stage`` names the stage every log record is tagged with."""

    def __init__(
        self,
        arm: Arm,
        gripper: Gripper,
        clock: Clock,
        scara: ScaraConfig,
        control: ControlConfig,
        log: PickLog,
    ) -> None:
        self.arm, self.gripper, self.clock = arm, gripper, clock
        self.scara, self.control, self.log = scara, control, log
        self.stage = "approach"
        self._last_ir: tuple[bool, bool] | None = None
        self.gave_up = False  # the last servo stopped at ``give_up_after``, unsettled

    # --- state -------------------------------------------------------------------------------

    def q(self) -> np.ndarray:
        return np.asarray(self.arm.joints().q, dtype=np.float64)

    def tip(self) -> np.ndarray:
        """(3,) the gripper tip now, arm frame, metres."""
        return forward(self.scara, self.q())

    def poll(self, watch: SensorWatch) -> GripperState:
        """Read the gripper, log an IR change, fold the readings into ``watch``."""
        s = self.gripper.state()
        ir = (bool(s.berry_inside), bool(s.passed_cutter))
        if ir != self._last_ir:
            self.log.event(
                self.stage, "ir", berry_inside=ir[0], passed_cutter=ir[1], tip=self.tip()
            )
            self._last_ir = ir
        watch.berry_inside |= ir[0]
        watch.passed_cutter |= ir[1]
        return s

    # --- motions -----------------------------------------------------------------------------

    def solve(self, p: np.ndarray, label: str) -> np.ndarray:
        """Joints for ``p`` near the current ones; logs and re-raises a refusal."""
        try:
            return inverse(self.scara, np.asarray(p, dtype=np.float64), near=self.q())
        except Unreachable as exc:
            self.log.event(self.stage, "refused", label=label, goal=p, reason=str(exc))
            raise

    def move_to(self, p: np.ndarray, label: str) -> SensorWatch:
        """Open-loop point-to-point move to the tip position ``p`` (3,), polling the sensors."""
        q_goal = self.solve(p, label)
        self.log.add("command", stage=self.stage, op="move", label=label, goal=p, q=q_goal)
        self.arm.move_joints(q_goal, self.control.speed_scale)
        watch = SensorWatch()
        t0 = self.clock.now()
        c = self.control
        window = (t0, self.tip())
        while self.arm.is_moving():
            self.poll(watch)
            now, tip = self.clock.now(), self.tip()
            if now - window[0] >= c.stall_time:
                moved = float(np.linalg.norm(tip - window[1]))
                away = float(np.linalg.norm(np.asarray(p) - tip))
                if moved < c.stall_distance and away <= 2 * c.stall_distance:
                    # at the goal and still: contact jitter keeps the driver "moving"
                    self.log.add("command", stage=self.stage, op="settled", label=label, tip=tip)
                    break
                if moved < c.stall_distance:
                    self.arm.stop()
                    self.log.event(self.stage, "blocked", label=label, goal=p, tip=tip)
                    raise MotionBlocked(
                        f"move {label!r} blocked at {np.round(tip, 4).tolist()}, "
                        f"{away:.4f} m short of {np.round(p, 4).tolist()}"
                    )
                window = (now, tip)
            if now - t0 > c.move_timeout:
                self.arm.stop()
                self.log.event(self.stage, "timeout", label=label, goal=p)
                raise MotionTimeout(f"move {label!r} to {np.round(p, 4).tolist()} timed out")
            self.clock.sleep(c.dt)
        self.poll(watch)
        return watch

    def move_through(self, points: Sequence[np.ndarray], labels: Sequence[str]) -> SensorWatch:
        """Open-loop moves through every point in turn (e.g. A -> B -> C -> D)."""
        for p in points:
            self.solve(p, "check")  # refuse the whole path before the first motion
        watch = SensorWatch()
        for p, label in zip(points, labels, strict=True):
            watch = watch.merge(self.move_to(p, label))
        return watch

    def servo(
        self,
        goal: Callable[[], np.ndarray | tuple[np.ndarray, np.ndarray]],
        threshold: float,
        label: str,
        give_up_after: float | None = None,
    ) -> SensorWatch:
        """Closed loop (paper Fig. 7): ask ``goal`` for the newest desired tip position each
        period and command proportional joint speeds until the error is below ``threshold``.

        ``goal`` may return a pair (aim, reference): the command drives towards ``aim`` while
        the error is measured to ``reference`` (a moving target's position now, the aim ahead
        of it by the loop's lag: a velocity feed-forward, logged as ``ref``).

        With ``give_up_after`` [s] a servo that has not settled by then stops and returns
        (event ``servo_gave_up``); otherwise ``servo_timeout`` raises :class:`MotionTimeout`.

        The acceleration limit applies over the measured period since the last command (the
        clock's time between commands, never less than ``control.dt``): a ``goal`` that takes
        long (a blocking look) must not make the command change slower than the arm may.
        """
        watch = SensorWatch()
        t0 = self.clock.now()
        zero = np.zeros(3)
        previous: np.ndarray | None = None
        t_last: float | None = None
        self.gave_up = False
        while True:
            out = goal()
            fed = isinstance(out, tuple)
            p, ref = out if isinstance(out, tuple) else (out, out)
            p, ref = np.asarray(p, dtype=np.float64), np.asarray(ref, dtype=np.float64)
            err = float(np.linalg.norm(ref - self.tip()))
            if err < threshold:
                self.arm.command_velocity(zero)
                self.log.add("command", stage=self.stage, op="servo_done", label=label, error=err)
                break
            if previous is None:  # the arm's velocity now, after the look (which takes time)
                previous = np.asarray(self.arm.joints().qd, dtype=np.float64)
            now = self.clock.now()
            period = self.control.dt if t_last is None else max(self.control.dt, now - t_last)
            t_last = now
            try:
                qd = joint_velocity_command(
                    self.scara, self.q(), p, self.control.gain, period, previous
                )
            except Unreachable as exc:
                self.arm.command_velocity(zero)
                self.log.event(self.stage, "refused", label=label, goal=p, reason=str(exc))
                raise
            self.arm.command_velocity(qd)
            previous = qd
            extra = {"ref": ref} if fed else {}
            self.log.add(
                "command",
                stage=self.stage,
                op="servo",
                label=label,
                goal=p,
                qd=qd,
                period=period,
                **extra,
            )
            self.poll(watch)
            if give_up_after is not None and self.clock.now() - t0 > give_up_after:
                self.arm.command_velocity(zero)
                self.log.event(self.stage, "servo_gave_up", label=label, goal=p, error=err)
                self.gave_up = True
                break
            if self.clock.now() - t0 > self.control.servo_timeout:
                self.arm.command_velocity(zero)
                self.log.event(self.stage, "timeout", label=label, goal=p, error=err)
                raise MotionTimeout(f"servo {label!r} did not settle (error {err:.4f} m)")
            self.clock.sleep(self.control.dt)
        self.poll(watch)
        return watch

    # --- fingers -----------------------------------------------------------------------------

    def _wait_fingers(self, op: str) -> None:
        t0 = self.clock.now()
        watch = SensorWatch()
        self.clock.sleep(self.control.dt)
        while self.poll(watch).busy:
            if self.clock.now() - t0 > self.control.gripper_timeout:
                raise MotionTimeout(f"gripper {op} did not finish")
            self.clock.sleep(self.control.dt)

    def open(self, wide: bool = False) -> None:
        self.log.add("command", stage=self.stage, op="open", wide=wide)
        self.gripper.open(wide)
        self._wait_fingers("open")

    def close(self) -> None:
        self.log.add("command", stage=self.stage, op="close")
        self.gripper.close()
        self._wait_fingers("close")
