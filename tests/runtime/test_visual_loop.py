"""hybrid_plus's closed visual loop (``ControlConfig.visual_loop``) on the scripted fake world
of ``test_state_machine``, with the simulator's perception latency (a LatencyStream, 0.11 s).

A target moving at constant velocity: the loop's servo aims ahead of the predicted target by
its own lag (velocity feed-forward), so it meets the target where it is; without it the tip
trails by the velocity times the loop's lag. The switch (``hybrid_plus-no_loop``) restores the
earlier commands exactly.
"""

import hashlib
import importlib.util
import json
import pathlib
import sys
from dataclasses import replace

import numpy as np
import pytest

from strawpick.config import ConfigError, from_mapping
from strawpick.runtime.control.state_machine import pick
from strawpick.runtime.control.stream import LatencyStream
from strawpick.runtime.hardware import Robot
from strawpick.runtime.picking_config import (
    ControlConfig,
    PickingConfig,
    config_for_label,
    load_picking_config,
    parse_method_label,
)
from strawpick.types import Box3D

# the scripted fake world of the state machine's tests
_spec = importlib.util.spec_from_file_location(
    "test_state_machine", pathlib.Path(__file__).with_name("test_state_machine.py")
)
assert _spec is not None and _spec.loader is not None
fake = sys.modules.setdefault("test_state_machine", importlib.util.module_from_spec(_spec))
_spec.loader.exec_module(fake)
SCARA, TARGET, World, StickyWorld, berry = (
    fake.SCARA,
    fake.TARGET,
    fake.World,
    fake.StickyWorld,
    fake.berry,
)
FakeArm, FakeClock, FakeGripper, FakePerception = (
    fake.FakeArm,
    fake.FakeClock,
    fake.FakeGripper,
    fake.FakePerception,
)

LATENCY = 0.11
GAIN = ControlConfig().gain  # 3 /s: a proportional servo trails a ramp by v / gain


def moving(world, velocity, start=None):
    """``world``'s target moves at ``velocity`` (3,) m/s, from the first opening of the
    fingers when ``start`` is "open"; every step's (time, target centre) is kept."""
    step, v = world.step, np.asarray(velocity, float)
    world.truth, world.at_open, world.go = [], [], start is None

    def go(w):
        w.at_open.append((w.t, w.tip().copy(), w.target.center.copy()))
        w.go = True

    def stepped(dt):
        step(dt)
        if world.go:
            world.target = Box3D(world.target.center + v * dt, world.target.size)
        world.truth.append((world.t, world.target.center.copy(), world.tip().copy()))

    world.step = stepped
    world.on_open.append(go)
    return world


def run(world, label, **control):
    clock = FakeClock(world)
    robot = Robot(FakeArm(world), FakeGripper(world), None, clock, np.eye(4))
    base = PickingConfig(scara=SCARA, control=replace(ControlConfig(), **control))
    stream = LatencyStream(FakePerception(world), clock, LATENCY)
    result = pick(robot, stream, 1, config_for_label(label, base))
    assert not world.violations, world.violations[:3]
    return result


def at(world, t):
    """(target centre, tip) of the fake world at time ``t``."""
    i = int(np.argmin([abs(s - t) for s, _, _ in world.truth]))
    return world.truth[i][1], world.truth[i][2]


def event(result, name):
    return next(e for e in result.events if e["name"] == name)


# --- stage 1: the servo meets a moving target ------------------------------------------------


def test_a_target_at_constant_velocity_is_met_where_it_is():
    """20 mm/s sideways, the servo to P1,l settling within 1 mm: the loop opens with the tip
    within 1.5 mm of the target's true vertical; without the loop (prediction to now, no
    feed-forward) the tip trails by v / gain and never settles, and hybrid (the view's target,
    0.11-0.22 s old) trails by more."""
    v = np.array([0.0, 0.02, 0.0])
    loop = moving(World(TARGET, []), v)
    r = run(loop, "hybrid_plus", p1_threshold=0.001)
    assert r.plans[0]["mode"] == "isolated" and r.outcome == "picked", r.reason
    t_open, tip, centre = loop.at_open[0]
    assert np.linalg.norm(tip[:2] - centre[:2]) < 0.0015
    refs = [c for c in r.log.records if c.get("op") == "servo" and c["label"] == "P1l"]
    assert refs and all("ref" in c for c in refs)
    # the aim led the reference by the velocity over the servo's lag (once the fit has it)
    lead = np.subtract(refs[-1]["goal"], refs[-1]["ref"])
    assert lead[1] == pytest.approx(v[1] / GAIN, abs=0.001)

    trails = {}
    for label in ("hybrid_plus-no_loop", "hybrid"):
        w = moving(World(TARGET, []), v)
        res = run(w, label, p1_threshold=0.001)
        assert res.outcome == "timeout" and "P1l" in res.reason  # it never caught up
        centre, tip = at(w, event(res, "timeout")["t"])
        trails[label] = float(centre[1] - tip[1])
        assert not any("ref" in c for c in res.log.records if c.get("op") == "servo")
    assert trails["hybrid_plus-no_loop"] == pytest.approx(v[1] / GAIN, abs=0.0015)
    assert trails["hybrid"] > v[1] * (1 / GAIN + LATENCY) - 0.0005


# --- stages 2 and 3: the rises follow the target -------------------------------------------


@pytest.mark.parametrize("label", ["hybrid_plus", "hybrid_plus-no_loop"])
def test_the_rises_follow_a_target_that_moves_once_the_ring_is_under_it(label):
    """The target drifts at 10 mm/s once the fingers open under it. With the loop the stage-2
    rise ends on its newest (predicted) vertical, and so does every stage-3 rise (the fake
    camera keeps seeing it); the open-loop rises end where the look saw it."""
    v = np.array([0.01, 0.0, 0.0])
    w = moving(World(TARGET, []), v, start="open")
    r = run(w, label)
    assert r.outcome == "picked", r.reason
    passed, cut = event(r, "passed_layer"), event(r, "cut")
    misses = []
    for e in (passed, cut):
        centre, tip = at(w, e["t"])
        misses.append(float(centre[0] - tip[0]))
    if label == "hybrid_plus":
        assert max(abs(m) for m in misses) < 0.003
    else:
        # at least the motion since the look (its latency) and the rise's own duration
        assert min(misses) > v[0] * LATENCY
        assert misses[1] > 0.004


def test_the_stage2_rise_never_chases_a_top_that_rides_up_on_the_fingers():
    """A berry stuck on the fingers lifts its top with the tip: the loop's rise stops at the
    top its round's look saw, as hybrid's open-loop rise does, and the recovery still fires."""
    w = StickyWorld(TARGET, [], sticks=1)
    r = run(w, "hybrid_plus")
    assert r.outcome == "picked", r.reason
    assert [x["kind"] for x in r.recoveries] == ["pushed_up"]
    passed = event(r, "passed_layer")
    assert passed["tip"][2] <= TARGET.top_z + 1e-3
    assert "servo_gave_up" not in [e["name"] for e in r.events if e["stage"] == "stage2"]


def test_rounds_are_planned_from_the_predicted_target():
    """A central obstacle and a target drifting at 10 mm/s: the round's A lies on the
    predicted target's vertical (ahead of the snapshot it was planned from), at most
    ``loop_max_shift`` from it; without the loop, on the snapshot's."""
    v = np.array([0.0, 0.01, 0.0])
    ahead = {}
    for label in ("hybrid_plus", "hybrid_plus-no_loop"):
        w = moving(World(TARGET, [berry(-0.020, 0.005, 0.185)]), v)
        r = run(w, label)
        (rnd, *_) = [p for p in r.plans if p["stage"] == "stage2" and "A" in p]
        snaps = [s for s in r.log.records if s["kind"] == "snapshot" and s["t"] <= rnd["t"]]
        seen = np.array(snaps[-1]["target"]["center_m"])
        ahead[label] = float(rnd["A"][1] - seen[1])
    assert ahead["hybrid_plus-no_loop"] == pytest.approx(0.0, abs=1e-9)
    # the snapshot is LATENCY old when planned: the prediction moves it by about v x LATENCY
    assert ahead["hybrid_plus"] == pytest.approx(v[1] * LATENCY, abs=0.0008)
    assert ahead["hybrid_plus"] <= ControlConfig().loop_max_shift


@pytest.mark.parametrize("obstacles", [[], [berry(-0.015, 0.0, 0.1475), berry(0.0, 0.02, 0.225)]])
def test_a_servoed_rise_takes_as_long_as_the_open_loop_move_it_replaces(obstacles):
    """On a still scene the loop's rises (a height ramp at the open-loop speed, fed forward)
    cost no time: every stage within 0.05 s of hybrid_plus-no_loop's on the robot clock."""
    loop = run(World(TARGET, list(obstacles)), "hybrid_plus")
    ref = run(World(TARGET, list(obstacles)), "hybrid_plus-no_loop")
    assert loop.outcome == ref.outcome == "picked"
    assert any(c.get("label") == "rise" and "ref" in c for c in loop.log.records)
    for stage, (t0, t1) in loop.stage_times().items():
        r0, r1 = ref.stage_times()[stage]
        assert (t1 - t0) == pytest.approx(r1 - r0, abs=0.05), stage


def test_a_rise_held_by_the_table_is_the_arms_working_space_limit_with_the_loop():
    w = World(TARGET, [], cutter=0.5, ceiling=0.25)
    r = run(w, "hybrid_plus")
    assert r.outcome == "arm_limit", r.reason
    blocked = event(r, "blocked")
    assert blocked["stage"] == "stage3" and blocked["tip"][2] == pytest.approx(0.25)
    assert r.duration_s < 2 * ControlConfig().move_timeout


def test_a_rise_to_the_arms_limit_ends_at_the_limit():
    w = World(TARGET, [], cutter=0.5)  # the berry never passes the cutter
    r = run(w, "hybrid_plus", visual_loop=True)
    assert r.outcome == "arm_limit" and "arm_limit" in [e["name"] for e in r.events]
    assert max(p[2] for p in w.trace) == pytest.approx(SCARA.z_limits[1])


# --- the switch restores the earlier behaviour exactly -------------------------------------


def digest(result):
    """sha256 of every command, plan and event of a pick, numbers rounded to 0.1 µm."""

    def rounded(x):
        if isinstance(x, float):
            return round(x, 7)
        if isinstance(x, list | tuple):
            return [rounded(v) for v in x]
        if isinstance(x, dict):
            return {k: rounded(v) for k, v in x.items()}
        if isinstance(x, np.ndarray):
            return rounded(x.tolist())
        return x

    recs = [r for r in result.log.records if r["kind"] in ("command", "plan", "event")]
    text = json.dumps(rounded(json.loads(json.dumps(recs, default=lambda o: o.tolist()))))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def cluster_world():
    obstacles = [berry(-0.015, 0.0, 0.1475), berry(-0.020, 0.005, 0.185), berry(0.0, 0.02, 0.225)]
    return World(TARGET, obstacles)


def drifting_world():
    return moving(World(TARGET, [berry(-0.020, 0.005, 0.185)]), [0.01, 0.005, 0.0])


def test_without_the_loop_the_commands_are_hybrid_plus_before_the_loop():
    """``hybrid_plus-no_loop`` gives the commands, plans and events hybrid_plus gave before
    the visual loop existed (the digests were taken from that code on these worlds)."""
    before = {"cluster": "a4b763be25fad173", "drifting": "7541a97f5d0ba7c2"}
    got = {
        "cluster": digest(run(cluster_world(), "hybrid_plus-no_loop")),
        "drifting": digest(run(drifting_world(), "hybrid_plus-no_loop")),
    }
    assert got == before
    # and the loop changes them
    assert digest(run(cluster_world(), "hybrid_plus")) != before["cluster"]


# --- config and labels ---------------------------------------------------------------------


def test_the_loop_switch_is_validated_and_has_an_ablation_label():
    assert ControlConfig().visual_loop and load_picking_config_default().control.visual_loop
    assert parse_method_label("hybrid_plus-no_loop") == ("hybrid_plus", ("loop",))
    cfg = config_for_label("hybrid_plus-no_loop-no_captured", PickingConfig())
    assert not cfg.control.visual_loop and not cfg.recovery.captured and cfg.recovery.pushed_up
    assert config_for_label("hybrid_plus-no_recovery", PickingConfig()).control.visual_loop
    with pytest.raises(ConfigError, match="only hybrid_plus takes"):
        parse_method_label("hybrid-no_loop")
    with pytest.raises(ConfigError, match="or -no_loop"):
        parse_method_label("hybrid_plus-no_lop")
    with pytest.raises(ConfigError, match=r"control\.visual_loop: expected true or false"):
        from_mapping(PickingConfig, {"control": {"visual_loop": "yes"}}, "runtime.yaml")
    with pytest.raises(ConfigError, match="visual_loop = 1: expected true or false"):
        ControlConfig(visual_loop=1)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="loop_max_shift"):
        from_mapping(PickingConfig, {"control": {"loop_max_shift": 8.0}}, "runtime.yaml")


def load_picking_config_default():
    from strawpick.runtime.picking_config import default_config_path

    return load_picking_config(default_config_path())
