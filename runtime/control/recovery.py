"""hybrid_plus's failure detection and recovery: the triggers, from the robot's own sensors and
views only, and the per-pick ledger that bounds and logs every recovery.

Two failures of the paper's Table 2 that the paper's method cannot see (Section 3.2: "the
control system ... could not recognize these failures"):

- pushed up (failure 2): in stage 3 the gripper has risen ``pushed_up_travel`` above where the
  target's top was when stage 3 began, and the upper IR sensor has still not seen the berry
  past the cutter (:func:`pushed_up_reason`). A berry that stayed where it hung would have
  passed the cutter by then; one that rides on the fingers (or on a branch the gripper lifts)
  never will, however high the arm goes.
- wrongly captured obstacle: before cutting, the lower IR sensor sees a berry while the
  camera sees the target outside the ring, or the camera sees another berry's box in the ring
  (:func:`captured_reason`), or an obstacle that lay in the ring's path vanished from the
  camera as the ring passed it (:class:`RingPath`: the gripper hides what it swallows).
  Closing would clamp that berry (Table 2's "other peduncle clamped") or cut the wrong one.

The recoveries themselves (lower, re-look, separate again) are the policy's
(:class:`~strawpick.runtime.control.hybrid.HybridPlus`); :class:`RecoveryLedger` counts their
tries and time against :class:`~strawpick.runtime.picking_config.RecoveryConfig` and logs each
as a ``recovery`` event (``recovery``: the kind, ``n``: the try, ``reason``) and a
``recovered`` event (its ``duration_s``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from strawpick.runtime.control.eyes import View
from strawpick.runtime.control.picklog import PickLog
from strawpick.runtime.hardware import Clock
from strawpick.runtime.picking_config import RECOVERIES, PlannerConfig, RecoveryConfig
from strawpick.types import Box3D


class Recover(Exception):
    """A failure detected mid-stage that a recovery may answer: ``kind`` (one of
    :data:`~strawpick.runtime.picking_config.RECOVERIES`) and the reason, in words."""

    def __init__(self, kind: str, reason: str) -> None:
        super().__init__(f"{kind}: {reason}")
        self.kind, self.reason = kind, reason


def pushed_up_reason(
    tip: np.ndarray, top_at_start: float, passed_cutter: bool, travel: float
) -> str | None:
    """Why the berry is taken to be pushed up, or None.

    tip: (3,) the gripper tip now, arm frame, metres; top_at_start: the target's top [m] as
    seen when stage 3 began (the camera loses the berry once it is in the gripper); travel
    [m]: how far above that top the tip goes before the cutter sensor must have seen it."""
    if passed_cutter:
        return None
    risen = float(tip[2]) - top_at_start
    if risen < travel:
        return None
    return (
        f"tip {1000 * risen:.0f} mm above the target's top without the berry past the cutter "
        f"(expected within {1000 * travel:.0f} mm)"
    )


def _near_axis(b: Box3D, tip: np.ndarray, ring_radius: float) -> bool:
    """``b``'s body reaches into the ring's vertical cylinder (centre within the ring radius
    plus half the box's width of the tip's vertical)."""
    return float(np.hypot(*(b.center[:2] - tip[:2]))) < ring_radius + float(b.size[0]) / 2


def _seen(b: Box3D, boxes: Sequence[Box3D], match: float) -> bool:
    return any(float(np.linalg.norm(o.center - b.center)) < match for o in boxes)


@dataclass
class RingPath:
    """The obstacles in the ring's path: seen with their bodies in the ring's cylinder and
    their tops above the tip (the ring will pass them as it rises), each kept as last seen.

    A berry the ring swallows disappears from the camera (the gripper hides it); one the
    fingers push aside is seen again beside them. :meth:`vanished` is what is left of the
    path and no longer seen once the tip has risen past it. match [m]: an obstacle of a new
    look within this distance of an entry is that entry seen again."""

    match: float = 0.025
    entries: list[Box3D] = field(default_factory=list)

    def update(self, tip: np.ndarray, view: View, ring_radius: float) -> None:
        gone = [e for e in self.entries if not _seen(e, view.obstacles, self.match)]
        ahead = [b for b in view.obstacles if _near_axis(b, tip, ring_radius) and b.top_z > tip[2]]
        self.entries = gone + ahead

    def vanished(self, tip: np.ndarray, view: View, ring_radius: float) -> list[Box3D]:
        return [
            e
            for e in self.entries
            if not _seen(e, view.obstacles, self.match)
            and e.center[2] < tip[2]
            and _near_axis(e, tip, ring_radius)
        ]


def captured_reason(
    tip: np.ndarray,
    view: View,
    ring_radius: float,
    berry_inside: bool,
    vanished: Sequence[Box3D] = (),
) -> str | None:
    """Why a berry other than the target is taken to be in the gripper, or None.

    tip: (3,) arm frame, metres; view: a fresh look (the target's box is fresh unless
    ``view.stale``: a target in the gripper is hidden from the camera, so a fresh target is
    outside it); ring_radius [m]: r_gri plus a margin; berry_inside: the lower IR sensor sees
    a berry (or the upper one sees it past the cutter); vanished: obstacles of the ring's
    path the camera lost as the ring passed them (:meth:`RingPath.vanished`), which count
    only while the IR sensors see a berry."""
    if berry_inside and not view.stale:
        t = view.target
        d = float(np.hypot(*(t.center[:2] - tip[:2])))
        if d > ring_radius or t.center[2] > tip[2]:
            where = "above the ring" if t.center[2] > tip[2] else f"{1000 * d:.0f} mm off the axis"
            return f"the cavity sensor sees a berry while the target is seen {where}"
    for k, b in enumerate(view.obstacles):
        d = float(np.hypot(*(b.center[:2] - tip[:2])))
        if d < ring_radius and b.bottom_z < tip[2] < b.top_z:
            return f"obstacle {k} seen in the ring ({1000 * d:.0f} mm off the axis)"
    if berry_inside and vanished:
        c = np.round(vanished[0].center, 3).tolist()
        return f"an obstacle in the ring's path, last seen at {c}, vanished as the ring passed it"
    return None


def widened(planner: PlannerConfig, drag_gain: float, delta_gain: float) -> PlannerConfig:
    """The planner after a recovery: drag caps ``k_central`` and ``k_top`` raised by
    ``drag_gain`` and the risk tolerance ``delta`` by ``delta_gain`` [m], each kept inside its
    field's accepted range."""
    hi = {f.name: f.metadata.get("hi") for f in fields(PlannerConfig)}

    def up(name: str, gain: float) -> float:
        value, limit = float(getattr(planner, name)) + gain, hi[name]
        return value if limit is None else min(value, float(limit))

    return replace(
        planner,
        k_central=up("k_central", drag_gain),
        k_top=up("k_top", drag_gain),
        delta=up("delta", delta_gain),
    )


class RecoveryLedger:
    """The recoveries of one pick: tries per kind, time spent, and their log events."""

    def __init__(self, cfg: RecoveryConfig, log: PickLog, clock: Clock) -> None:
        self.cfg, self.log, self.clock = cfg, log, clock
        self.tries: dict[str, int] = dict.fromkeys(RECOVERIES, 0)
        self.spent = 0.0  # seconds, every finished recovery of this pick
        self.history: list[dict[str, Any]] = []
        self._started: float | None = None
        self._declined: set[str] = set()

    def enabled(self, kind: str) -> bool:
        return bool(getattr(self.cfg, kind))

    def allowed(self, kind: str) -> bool:
        """The recovery ``kind`` is on, has tries left, and the pick has recovery time left."""
        limit = {"pushed_up": self.cfg.pushed_up_tries, "captured": self.cfg.captured_tries}[kind]
        return self.enabled(kind) and self.tries[kind] < limit and self.spent < self.cfg.max_time

    def begin(self, stage: str, kind: str, reason: str, tip: np.ndarray) -> None:
        self.tries[kind] += 1
        self._started = self.clock.now()
        n = self.tries[kind]
        self.history.append({"kind": kind, "n": n, "reason": reason, "t": self._started})
        self.log.event(stage, "recovery", recovery=kind, n=n, reason=reason, tip=tip)

    def end(self, stage: str, kind: str) -> None:
        assert self._started is not None
        took = self.clock.now() - self._started
        self.spent += took
        self._started = None
        self.log.event(stage, "recovered", recovery=kind, n=self.tries[kind], duration_s=took)

    def declined(self, stage: str, kind: str, reason: str) -> None:
        """A detected failure no recovery answers (no tries or time left); logged once per
        kind and pick."""
        if kind not in self._declined:
            self._declined.add(kind)
            self.log.event(stage, "recovery_declined", recovery=kind, reason=reason)
