"""What one pick carries from stage to stage, and the result it ends with.

A :class:`PickContext` bundles the motions, the view, the log and the counters of one pick; a
policy's stage functions take it and either return (the stage is done) or raise
:class:`PickAbort` with an outcome. :class:`PickResult` is what the caller (the harvest loop,
the simulated evaluation) gets back.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from strawpick.runtime.control.eyes import Eyes
from strawpick.runtime.control.motion import Motion, SensorWatch
from strawpick.runtime.control.picklog import PickLog, jsonable
from strawpick.runtime.control.recovery import RecoveryLedger
from strawpick.runtime.hardware import PerceptionSource, Robot
from strawpick.runtime.picking_config import PickingConfig, planner_for

#: The stages in order; "detach" closes the fingers and moves down.
STAGES: tuple[str, ...] = ("stage1", "stage2", "stage3", "detach")

#: Every outcome a pick can end with.
OUTCOMES: tuple[str, ...] = (
    "picked",  # fingers closed with the berry past the cutter, moved down to detach
    "skipped",  # stage 2: the berry never entered within max_rounds_stage2 rounds
    "arm_limit",  # stages 2-3: the arm's workspace ended (a limit, or the arm was blocked)
    "unreachable",  # stage 1: a point outside the workspace (refused, nothing commanded)
    "target_not_found",  # the target was not in view at the start
    "timeout",  # a motion, servo or the fingers did not finish in time
    "refused",  # the guarded arm refused a command outside the arm's limits and stopped it
)


class PickAbort(Exception):
    """Ends a pick early with ``outcome`` (one of :data:`OUTCOMES`) and a reason."""

    def __init__(self, outcome: str, reason: str) -> None:
        super().__init__(f"{outcome}: {reason}")
        self.outcome, self.reason = outcome, reason


@dataclass
class PickResult:
    """The robot's own account of one pick (the simulator judges the truth separately).

    outcome: one of :data:`OUTCOMES`; stage: the last stage entered; rounds: look-and-move
    rounds per stage; plans: every plan made, in order (stage 1 and each drag-push round);
    events: the log's event records (time, stage, name, details); duration_s: robot clock.
    """

    target_id: int
    method: str
    outcome: str
    stage: str
    reason: str
    rounds: dict[str, int]
    plans: list[dict[str, Any]]
    events: list[dict[str, Any]]
    duration_s: float
    log: PickLog = field(repr=False)
    recoveries: list[dict[str, Any]] = field(default_factory=list)

    @property
    def success(self) -> bool:
        return self.outcome == "picked"

    def stage_times(self) -> dict[str, tuple[float, float | None]]:
        """stage -> (entered, left) on the robot clock; left is None for the stage it ended in."""
        times: dict[str, tuple[float, float | None]] = {}
        for e in self.events:
            if e["name"] == "stage_entered":
                times[e["stage"]] = (e["t"], None)
            elif e["name"] == "stage_left" and e["stage"] in times:
                times[e["stage"]] = (times[e["stage"]][0], e["t"])
        return times

    def event_names(self) -> list[str]:
        """``"stage:name"`` for every event, in order (e.g. ``"stage2:round"``)."""
        return [f"{e['stage']}:{e['name']}" for e in self.events]

    def to_dict(self) -> dict[str, Any]:
        return {
            "target_id": self.target_id,
            "method": self.method,
            "outcome": self.outcome,
            "stage": self.stage,
            "reason": self.reason,
            "rounds": dict(self.rounds),
            "plans": jsonable(self.plans),
            "events": jsonable(self.events),
            "duration_s": round(self.duration_s, 6),
            "recoveries": jsonable(self.recoveries),
            "stage_times": {k: list(v) for k, v in self.stage_times().items()},
        }


class PickContext:
    """The handles and counters of one pick of ``target_id``."""

    def __init__(
        self, robot: Robot, perception: PerceptionSource, target_id: int, cfg: PickingConfig
    ) -> None:
        self.robot, self.perception, self.target_id, self.cfg = robot, perception, target_id, cfg
        self.planner = planner_for(cfg)  # obstacle_extent resolved for the method
        self.log = PickLog(robot.clock)
        self.motion = Motion(
            robot.arm, robot.gripper, robot.clock, cfg.scara, cfg.control, self.log
        )
        self.eyes = Eyes(perception, self.log, target_id, cfg.control.predict_window)
        self.stage = "approach"
        self.rounds = {"stage1": 0, "stage2": 0, "stage3": 0}
        self.plans: list[dict[str, Any]] = []
        self.watch = SensorWatch()
        self.berry_seen = False  # the lower IR sensor has seen a berry in this pick
        self.blind_rounds = 0  # rounds of stages 2-3 before it did
        self.retreat_z: float | None = None
        self.recovery = RecoveryLedger(cfg.recovery, self.log, robot.clock)

    def enter(self, stage: str) -> None:
        self.stage = self.motion.stage = self.eyes.stage = stage
        self.watch = SensorWatch()  # the IR readings of this stage only
        self.log.event(stage, "stage_entered", tip=self.motion.tip())

    def leave(self, stage: str) -> None:
        self.log.event(stage, "stage_left", tip=self.motion.tip(), rounds=self.rounds.get(stage))

    def record_plan(self, plan: Any) -> None:
        record = self.log.add("plan", stage=self.stage, plan=plan)
        self.plans.append({"stage": self.stage, "t": record["t"], **record["plan"]})

    def sensed(self, watch: SensorWatch) -> SensorWatch:
        """Fold a motion's sensor readings into the stage's and return the stage's."""
        self.watch = self.watch.merge(watch)
        self.berry_seen |= watch.berry_inside
        return self.watch

    def z_max(self) -> float:
        return float(self.cfg.scara.z_limits[1])

    def z_min(self) -> float:
        return float(self.cfg.scara.z_limits[0])

    def clip_z(self, p: np.ndarray) -> np.ndarray:
        """``p`` with its height clipped into the vertical axis' range."""
        return np.array([p[0], p[1], float(np.clip(p[2], self.z_min(), self.z_max()))])
