"""hybrid_plus's failure detection and recovery (runtime/control/recovery.py): each trigger on
exact geometry, the bounds in tries and time, the config switches and the ablation labels.
The recoveries themselves run on the scripted fake world in test_state_machine.py (a berry
that rides up on the fingers, an obstacle the ring swallows)."""

from dataclasses import dataclass, replace

import numpy as np
import pytest

from strawpick.config import ConfigError, from_mapping
from strawpick.runtime.control.eyes import View
from strawpick.runtime.control.picklog import PickLog
from strawpick.runtime.control.recovery import (
    RecoveryLedger,
    RingPath,
    captured_reason,
    pushed_up_reason,
    widened,
)
from strawpick.runtime.picking_config import (
    PickingConfig,
    PlannerConfig,
    RecoveryConfig,
    config_for_label,
    parse_method_label,
)
from strawpick.types import Box3D

RING = 0.0175 + 0.005  # r_gri + ring_margin


def view(target, obstacles=(), stale=False):
    return View(target, stale, tuple(obstacles), 0.0)


# --- triggers ---------------------------------------------------------------------------------


def test_pushed_up_fires_only_past_the_expected_travel_without_the_cutter_sensor():
    top = 0.22
    assert pushed_up_reason(np.array([0.3, 0.05, top + 0.059]), top, False, 0.06) is None
    reason = pushed_up_reason(np.array([0.3, 0.05, top + 0.061]), top, False, 0.06)
    assert reason is not None and "61 mm above" in reason
    assert pushed_up_reason(np.array([0.3, 0.05, top + 0.2]), top, True, 0.06) is None


def test_captured_when_the_target_is_seen_outside_the_ring_while_the_cavity_sensor_is_on():
    tip = np.array([0.30, 0.05, 0.25])
    aside = Box3D([0.33, 0.05, 0.24], [0.03, 0.03, 0.04])  # 30 mm off the axis, below the tip
    reason = captured_reason(tip, view(aside), RING, berry_inside=True)
    assert reason is not None and "30 mm off the axis" in reason
    above = Box3D([0.30, 0.05, 0.27], [0.03, 0.03, 0.04])  # on the axis, above the ring
    assert "above the ring" in captured_reason(tip, view(above), RING, True)
    assert captured_reason(tip, view(aside), RING, berry_inside=False) is None  # nothing inside
    # a stale target is the last known box: the camera lost it (the gripper hides it)
    assert captured_reason(tip, view(aside, stale=True), RING, True) is None
    inside = Box3D([0.305, 0.05, 0.23], [0.03, 0.03, 0.04])  # 5 mm off, under the tip
    assert captured_reason(tip, view(inside), RING, True) is None


def test_captured_when_an_obstacle_box_crosses_the_ring():
    tip = np.array([0.30, 0.05, 0.25])
    target = Box3D([0.30, 0.05, 0.23], [0.03, 0.03, 0.04])
    crossing = Box3D([0.31, 0.05, 0.25], [0.025, 0.025, 0.025])  # 10 mm off, across the ring
    reason = captured_reason(tip, view(target, [crossing], stale=True), RING, False)
    assert reason is not None and "obstacle 0 seen in the ring (10 mm" in reason
    beside = Box3D([0.33, 0.05, 0.25], [0.025, 0.025, 0.025])  # 30 mm off: outside the ring
    assert captured_reason(tip, view(target, [beside], stale=True), RING, False) is None


def test_ring_path_keeps_an_obstacle_that_vanished_as_the_ring_passed_it():
    target = Box3D([0.30, 0.05, 0.20], [0.03, 0.03, 0.04])
    ob = Box3D([0.32, 0.05, 0.20], [0.025, 0.025, 0.025])  # 20 mm off: its body in the ring
    far = Box3D([0.38, 0.05, 0.20], [0.025, 0.025, 0.025])  # 80 mm off: never in the path
    path = RingPath()
    low = np.array([0.30, 0.05, 0.18])
    path.update(low, view(target, [ob, far]), RING)
    assert path.entries == [ob]
    high = np.array([0.30, 0.05, 0.23])  # the tip rose past its centre; the camera lost it
    (gone,) = path.vanished(high, view(target, [far]), RING)
    assert gone is ob
    assert path.vanished(low, view(target, [far]), RING) == []  # not yet passed: no verdict
    seen_aside = Box3D([0.335, 0.05, 0.20], [0.025, 0.025, 0.025])  # pushed 15 mm: seen again
    assert path.vanished(high, view(target, [seen_aside, far]), RING) == []
    reason = captured_reason(high, view(target, [far], stale=True), RING, True, [gone])
    assert reason is not None and "vanished as the ring passed it" in reason
    assert captured_reason(high, view(target, [far], stale=True), RING, False, [gone]) is None


# --- bounds, switches, labels -----------------------------------------------------------------


@dataclass
class Clock:
    t: float = 0.0

    def now(self):
        return self.t

    def sleep(self, s):
        self.t += s


def test_ledger_bounds_tries_per_kind_and_time_per_pick():
    clock = Clock()
    cfg = RecoveryConfig(pushed_up_tries=2, captured_tries=1, max_time=5.0)
    ledger = RecoveryLedger(cfg, PickLog(clock), clock)
    tip = np.zeros(3)
    for _ in range(2):
        assert ledger.allowed("pushed_up")
        ledger.begin("stage3", "pushed_up", "why", tip)
        clock.sleep(1.0)
        ledger.end("stage3", "pushed_up")
    assert not ledger.allowed("pushed_up") and ledger.allowed("captured")
    ledger.begin("stage3", "captured", "why", tip)
    clock.sleep(3.5)
    ledger.end("stage3", "captured")
    assert ledger.spent == pytest.approx(5.5) and not ledger.allowed("captured")
    timed = RecoveryLedger(replace(cfg, captured_tries=5), PickLog(clock), clock)
    timed.spent = 5.0  # the pick's recovery time is used up: no kind may start
    assert not timed.allowed("captured") and not timed.allowed("pushed_up")
    events = [e for e in ledger.log.events() if e["name"] == "recovery"]
    assert [(e["recovery"], e["n"]) for e in events] == [
        ("pushed_up", 1),
        ("pushed_up", 2),
        ("captured", 1),
    ]
    off = RecoveryLedger(cfg.without(("pushed_up",)), PickLog(clock), clock)
    assert not off.allowed("pushed_up") and off.allowed("captured")


def test_widened_planner_stays_in_its_fields_ranges():
    pl = PlannerConfig()
    once = widened(pl, 1.0, 0.005)
    assert (once.k_central, once.k_top, once.delta) == pytest.approx((2.0, 3.0, 0.013))
    many = pl
    for _ in range(10):
        many = widened(many, 1.0, 0.005)
    assert (many.k_central, many.k_top, many.delta) == pytest.approx((5.0, 5.0, 0.05))


def test_method_labels_switch_recoveries_off():
    assert parse_method_label("hybrid") == ("hybrid", ())
    assert parse_method_label("hybrid_plus-no_pushed_up") == ("hybrid_plus", ("pushed_up",))
    assert parse_method_label("hybrid_plus-no_recovery") == (
        "hybrid_plus",
        ("pushed_up", "captured"),
    )
    cfg = config_for_label("hybrid_plus-no_captured", PickingConfig())
    assert cfg.method == "hybrid_plus" and cfg.recovery.pushed_up and not cfg.recovery.captured
    for bad, msg in (
        ("hybrid-no_captured", "only hybrid_plus"),
        ("hybrid_plus-no_wind", "unknown recovery 'wind'"),
        ("hybrid_plus-captured", "only hybrid_plus takes -no_"),
        ("fast", "'fast' is not one of"),
    ):
        with pytest.raises(ConfigError, match=msg):
            parse_method_label(bad)


def test_recovery_config_is_validated_where_it_enters():
    cfg = from_mapping(PickingConfig, {"recovery": {"pushed_up": False, "max_time": 3.0}}, "x")
    assert not cfg.recovery.pushed_up and cfg.recovery.max_time == 3.0
    with pytest.raises(ConfigError, match="pushed_up_tries"):
        from_mapping(PickingConfig, {"recovery": {"pushed_up_tries": -1}}, "runtime.yaml")
    with pytest.raises(ConfigError, match="pushed_up_travel"):
        RecoveryConfig(pushed_up_travel=float("nan"))
    with pytest.raises(ConfigError, match="unknown recovery"):
        RecoveryConfig().without(("wind",))
