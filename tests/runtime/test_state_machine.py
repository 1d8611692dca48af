"""The picking state machine driven by a scripted fake world (pure Python, no simulator).

The fake arm integrates joint motions when the fake clock sleeps; the fake gripper's IR
sensors look at the truth (the berry is inside when the open ring's tip is under it, past the
cutter 10 mm above its top); the fake perception reports the truth, or drops the target when a
script says so. Each test follows one of the paper's sequences.
"""

from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from strawpick.runtime.control.kinematics import ScaraConfig, forward, inverse, within_limits
from strawpick.runtime.control.picklog import read_jsonl
from strawpick.runtime.control.state_machine import harvest, pick
from strawpick.runtime.control.stream import LatencyStream
from strawpick.runtime.hardware import GripperState, JointState, Robot
from strawpick.runtime.picking_config import ControlConfig, PickingConfig, RecoveryConfig
from strawpick.runtime.planning.stages import plan_scene
from strawpick.types import Berry3D, Box3D, Snapshot

SCARA = ScaraConfig(z_limits=(0.0, 0.30))
TARGET = Box3D([0.30, 0.05, 0.20], [0.03, 0.03, 0.04])  # bottom 0.18, top 0.22
CUTTER = 0.010  # the berry has passed the cutter with the tip 10 mm above its top


def berry(dx, dy, low_z, h=0.025):
    return Box3D([0.30 + dx, 0.05 + dy, low_z + h / 2], [0.025, 0.025, h])


@dataclass
class World:
    target: Box3D
    obstacles: list
    q: np.ndarray = field(default_factory=lambda: inverse(SCARA, [0.30, 0.05, 0.05]))
    t: float = 0.0
    goal: np.ndarray | None = None
    scale: float = 1.0
    qd: np.ndarray = field(default_factory=lambda: np.zeros(3))
    opening: float = 0.0
    busy_until: float = 0.0
    lose_target_above: float | None = None  # tip height at which tracking drops the target
    never_enters: bool = False
    pushed_up: bool = False  # the berry rides up on the gripper's tip and never enters
    cutter: float = CUTTER
    ceiling: float | None = None  # the underside of the table: the arm cannot rise above it
    on_open: list = field(default_factory=list)  # scripts run when the fingers open
    moves: list = field(default_factory=list)
    trace: list = field(default_factory=list)
    violations: list = field(default_factory=list)
    opens: list = field(default_factory=list)

    def tip(self):
        return forward(SCARA, self.q)

    def step(self, dt):
        if self.goal is not None:
            delta = self.goal - self.q
            room = SCARA.speed * self.scale * dt
            self.q = self.q + np.clip(delta, -room, room)
            if np.all(np.abs(self.goal - self.q) < 1e-12):
                self.goal = None
        else:
            self.q = self.q + self.qd * dt
        if self.ceiling is not None and self.q[2] > self.ceiling:
            self.q = np.array([self.q[0], self.q[1], self.ceiling])
        if not within_limits(SCARA, self.q, tol=1e-9):
            self.violations.append(self.q.copy())
        self.obstacles = [self.shoved(b) for b in self.obstacles]
        tip = self.tip()
        lift = tip[2] - self.target.bottom_z
        near = np.hypot(*(tip[:2] - self.target.center[:2])) < 0.0175
        if self.pushed_up and near and lift > 0:
            self.target = Box3D(self.target.center + [0.0, 0.0, lift], self.target.size)
        self.t += dt
        self.trace.append(self.tip())

    def shoved(self, b):
        """An obstacle the fingers touch (the 30 mm under the tip; a ring of the opening radius,
        or an 8 mm cone when closed) is pushed out to contact distance."""
        tip = self.tip()
        off = b.center[:2] - tip[:2]
        body = self.opening if self.opening > 0 else 0.008
        d, contact = float(np.hypot(*off)), body + b.size[0] / 2
        if tip[2] < b.bottom_z or tip[2] - 0.03 > b.top_z or d >= contact:
            return b
        direction = off / d if d > 1e-9 else np.array([1.0, 0.0])
        return Box3D([*(tip[:2] + contact * direction), b.center[2]], b.size)

    def inside(self):
        tip, t = self.tip(), self.target
        near = np.hypot(*(tip[:2] - t.center[:2])) < 0.0175
        return bool(
            self.opening > 0 and near and tip[2] > t.bottom_z + 0.005 and not self.never_enters
        )


class FakeClock:
    def __init__(self, world):
        self.w = world

    def now(self):
        return self.w.t

    def sleep(self, seconds):
        self.w.step(seconds)


class FakeArm:
    def __init__(self, world):
        self.w = world

    def joints(self):
        return JointState(self.w.q.copy(), np.zeros(3), self.w.t)

    def command_velocity(self, qd):
        qd = np.asarray(qd, float)
        if np.any(np.abs(qd) > SCARA.speed + 1e-9):
            self.w.violations.append(("speed", qd))
        self.w.goal, self.w.qd = None, qd

    def move_joints(self, q, speed_scale=1.0):
        if not within_limits(SCARA, q):
            self.w.violations.append(("goal", q))
        self.w.moves.append(forward(SCARA, q))
        self.w.goal, self.w.scale, self.w.qd = np.asarray(q, float), speed_scale, np.zeros(3)

    def is_moving(self):
        return self.w.goal is not None

    def stop(self):
        self.w.goal, self.w.qd = None, np.zeros(3)


class FakeGripper:
    def __init__(self, world):
        self.w = world

    def open(self, wide=False):
        self.w.opening = 0.025 if wide else 0.0175
        self.w.opens.append((wide, self.w.tip()))
        self.w.busy_until = self.w.t + 0.1
        for script in self.w.on_open:
            script(self.w)

    def close(self):
        self.w.opening = 0.0
        self.w.busy_until = self.w.t + 0.1

    def state(self):
        inside = self.w.inside()
        passed = inside and self.w.tip()[2] >= self.w.target.top_z + self.w.cutter
        busy = self.w.t < self.w.busy_until
        return GripperState(self.w.opening, inside, passed, busy, self.w.t)


class FakePerception:
    def __init__(self, world):
        self.w = world
        self.target_id = None

    def set_target(self, track_id):
        self.target_id = track_id

    def snapshot(self):
        w = self.w
        obstacles = tuple(Berry3D(b, "unripe") for b in w.obstacles)
        seen = w.lose_target_above is None or w.tip()[2] < w.lose_target_above
        target = Berry3D(w.target, "ripe", track_id=1)
        return Snapshot(
            w.t,
            (target, *obstacles) if seen else obstacles,
            target=target if seen and self.target_id == 1 else None,
            obstacles=obstacles,
        )


def run(world, method="hybrid", **cfg):
    robot = Robot(FakeArm(world), FakeGripper(world), None, FakeClock(world), np.eye(4))
    config = PickingConfig(method=method, scara=SCARA, **cfg)
    result = pick(robot, FakePerception(world), 1, config)
    assert not world.violations, world.violations[:3]
    return result


def names(result, stage=None):
    return [e["name"] for e in result.events if stage is None or e["stage"] == stage]


def passed_near(world, point, tol):
    return min(np.linalg.norm(p - point) for p in world.trace) < tol


def test_isolated_target_goes_to_p1l_opens_wide_and_detaches():
    world = World(TARGET, [])
    r = run(world)
    assert r.outcome == "picked", r.reason
    assert r.plans[0]["mode"] == "isolated"
    (wide, at), *_ = world.opens
    assert wide and at == pytest.approx([0.30, 0.05, 0.149], abs=0.005)  # P1,l within 5 mm
    assert [p["stage"] for p in r.plans] == ["stage1"]  # no drag-push anywhere
    stage1 = [n for n in names(r, "stage1") if n != "ir"]
    assert stage1 == ["stage_entered", "mode", "reached", "stage_left"]
    assert "passed_layer" in names(r, "stage2") and "cut" in names(r, "detach")
    cut_z = next(e["tip"][2] for e in r.events if e["name"] == "cut")
    assert world.tip()[2] == pytest.approx(cut_z - 0.03, abs=1e-6)  # moved down 30 mm
    assert world.opening == 0.0


def test_bottom_obstacle_only_is_pushed_from_p0_to_p1():
    world = World(TARGET, [berry(-0.015, 0.0, 0.1475)])
    r = run(world)
    assert r.outcome == "picked", r.reason
    s1 = r.plans[0]
    assert s1["mode"] == "push" and s1["P0"] == pytest.approx([0.335, 0.05, 0.179])
    reached = [e["point"] for e in r.events if e["name"] == "reached"]
    assert reached == ["P0", "P1"]
    assert passed_near(world, np.array(s1["P0"]), 0.010)  # the 10 mm threshold
    (wide, at), *_ = world.opens
    assert not wide and at == pytest.approx([0.30, 0.05, 0.179], abs=0.005)
    assert r.rounds["stage2"] == 1  # one rise through the empty central layer


def test_central_group_of_two_gets_one_drag_push():
    obstacles = [berry(-0.020, 0.005, 0.185), berry(-0.018, -0.012, 0.192)]
    world = World(TARGET, obstacles)
    r = run(world)
    assert r.outcome == "picked", r.reason
    rounds = [p for p in r.plans if p["stage"] == "stage2"]
    assert len(rounds) == 1 and rounds[0]["group"] == [0, 1]
    expected = plan_scene(TARGET, obstacles, PickingConfig().gripper, PickingConfig().planner)
    for key in "ABCD":
        assert rounds[0][key] == pytest.approx(getattr(expected.stage2[0], key), abs=1e-6)
        assert passed_near(world, np.array(rounds[0][key]), 1e-4)  # open loop: exactly there
    kinds = [e["action"] for e in r.events if e["name"] == "round" and e["stage"] == "stage2"]
    assert kinds == ["drag_push", "rise"]


def test_top_obstacle_gets_a_stage3_drag_push_with_k2():
    world = World(TARGET, [berry(0.0, 0.02, 0.225)])
    r = run(world)
    assert r.outcome == "picked", r.reason
    (top,) = [p for p in r.plans if p["stage"] == "stage3"]
    assert top["layer"] == "top" and top["drag"] == pytest.approx([0.0, -0.0055], abs=1e-6)
    assert passed_near(world, np.array(top["B"]), 1e-4)


def test_target_lost_midway_keeps_its_last_position_and_obstacles_update():
    obstacle = berry(-0.020, 0.005, 0.195)
    world = World(TARGET, [obstacle], lose_target_above=0.182)

    def move_obstacle(w):  # while the target is lost, the obstacle swings to the other side
        w.obstacles = [berry(0.020, 0.005, 0.195)]

    world.on_open.append(move_obstacle)
    r = run(world)
    assert r.outcome == "picked", r.reason
    assert "target_lost" in names(r)
    (rnd,) = [p for p in r.plans if p["stage"] == "stage2"]
    assert rnd["A"][:2] == pytest.approx([0.30, 0.05])  # the last known centre line
    assert rnd["drag"][0] < 0  # dragged away from the obstacle's new side (+x)
    stale = [s for s in r.log.records if s["kind"] == "snapshot" and s["target"] is None]
    assert stale


def test_berry_that_never_enters_is_skipped_after_five_rounds():
    world = World(TARGET, [berry(-0.020, 0.005, 0.185)], never_enters=True)
    r = run(world)
    assert r.outcome == "skipped"
    # a drag-push and the rise through the central layer, then three rises in stage 3
    assert (r.rounds["stage2"], r.rounds["stage3"], r.rounds["without_berry"]) == (2, 3, 5)
    assert "skip" in names(r, "stage3") and "cut" not in names(r)
    assert world.opening == 0.0 and world.tip()[2] < TARGET.bottom_z  # retreated and closed


def test_berry_pushed_up_by_the_gripper_is_skipped_in_stage2():
    small = Box3D(TARGET.center, [0.02, 0.02, 0.02])  # each rise lifts it by its height
    world = World(small, [], pushed_up=True)
    r = run(world)
    assert r.outcome == "skipped" and r.rounds["stage2"] == 5
    assert names(r, "stage2").count("round") == 5 and "skip" in names(r, "stage2")
    assert world.target.bottom_z > small.bottom_z + 0.05  # it rode up on the gripper


def test_arm_limit_in_stage3():
    world = World(TARGET, [], cutter=0.5)  # the berry never passes the cutter
    r = run(world)
    assert r.outcome == "arm_limit" and r.stage == "stage3"
    assert "arm_limit" in names(r, "stage3")
    assert max(p[2] for p in world.trace) == pytest.approx(SCARA.z_limits[1])
    assert "cut" not in names(r)  # never closed on an unchecked berry


def test_an_arm_held_by_the_table_is_its_working_space_limit():
    world = World(TARGET, [], cutter=0.5, ceiling=0.25)
    r = run(world)
    assert r.outcome == "arm_limit" and "blocked" in names(r, "stage3")
    blocked = next(e for e in r.events if e["name"] == "blocked")
    assert blocked["tip"][2] == pytest.approx(0.25)
    assert r.duration_s < PickingConfig().control.move_timeout  # found by the stall check


def test_unreachable_target_is_refused_without_a_motion():
    far = Box3D([0.60, 0.0, 0.20], [0.03, 0.03, 0.04])
    world = World(far, [])
    r = run(world)
    assert r.outcome == "unreachable"
    assert "refused" in names(r)
    assert world.moves == [] and np.all(world.qd == 0)


@pytest.mark.parametrize("method", ["direct", "look_once", "hybrid_single_look", "hybrid_plus"])
def test_every_method_picks_a_cluster_with_all_layers(method, tmp_path):
    obstacles = [berry(-0.015, 0.0, 0.1475), berry(-0.020, 0.005, 0.185), berry(0.0, 0.02, 0.225)]
    world = World(TARGET, obstacles)
    r = run(world, method, log_path=tmp_path / "picks.jsonl")
    assert r.outcome == "picked", r.reason
    records = read_jsonl(tmp_path / "picks.jsonl")
    assert records[-1]["kind"] == "result" and records[-1]["method"] == method
    assert {"event", "snapshot", "plan", "command"} <= {x["kind"] for x in records}
    ir = [x for x in records if x.get("name") == "ir"]
    assert any(x["berry_inside"] for x in ir) and any(x["passed_cutter"] for x in ir)
    assert not ir[-1]["berry_inside"]  # closed fingers: the fake's sensors see nothing
    assert set(records[-1]["stage_times"]) == {"stage1", "stage2", "stage3", "detach"}


def test_look_once_perceives_once_and_zigzags():
    world = World(TARGET, [berry(-0.015, 0.0, 0.1475), berry(-0.020, 0.005, 0.185)])
    r = run(world, "look_once")
    assert sum(x["kind"] == "snapshot" for x in r.log.records) == 1
    assert r.plans[0]["mode"] == "push" and r.plans[0]["P1"] == pytest.approx([0.3, 0.05, 0.179])
    plan = r.plans[1]
    assert len(plan["approach"]) == 1 + PickingConfig().planner.zigzag_segments
    assert len(plan["central"]) == PickingConfig().planner.zigzag_segments


def test_hybrid_plus_pushes_again_when_an_obstacle_moves_in():
    world = World(TARGET, [berry(-0.015, 0.0, 0.1475)])

    def fall_back(w):
        if len(w.opens) == 1:  # after the first push the obstacle swings back under the target
            w.obstacles = [berry(0.012, 0.0, 0.12)]  # below the fingers: untouched

    world.on_open.append(fall_back)
    r = run(world, "hybrid_plus")
    assert "repush" in names(r, "stage1")
    assert len(world.opens) >= 2
    hybrid = World(TARGET, [berry(-0.015, 0.0, 0.1475)])
    hybrid.on_open.append(fall_back)
    assert "repush" not in names(run(hybrid, "hybrid"))


def test_hybrid_plus_predicts_a_moving_target():
    world = World(TARGET, [])
    velocity = np.array([0.02, 0.0, 0.0])  # 20 mm/s sideways
    step = world.step

    def moving(dt):
        step(dt)
        world.target = Box3D(world.target.center + velocity * dt, world.target.size)

    world.step = moving
    ctl = replace(ControlConfig(), predict_horizon=0.2)
    r = run(world, "hybrid_plus", control=ctl)
    assert r.plans[0]["mode"] == "isolated"
    # the servo aimed ahead of the target's measured position
    goals = [c for c in r.log.records if c["kind"] == "command" and c.get("op") == "servo"]
    snaps = [s for s in r.log.records if s["kind"] == "snapshot"]
    assert goals[-1]["goal"][0] > snaps[-1]["target"]["center_m"][0] + 0.001


def test_harvest_picks_every_reachable_ripe_berry_once():
    world = World(TARGET, [])
    robot = Robot(FakeArm(world), FakeGripper(world), None, FakeClock(world), np.eye(4))
    results = harvest(robot, FakePerception(world), PickingConfig(scara=SCARA), max_picks=3)
    assert [r.target_id for r in results] == [1] and results[0].outcome == "picked"
    assert world.q == pytest.approx(PickingConfig().home)  # back home, down first
    assert world.moves[-2][2] == pytest.approx(PickingConfig().home[2])


def test_hybrid_plus_servos_the_drag_closed_loop():
    obstacles = [berry(-0.020, 0.005, 0.185), berry(-0.018, -0.012, 0.192)]
    world = World(TARGET, obstacles)
    r = run(world, "hybrid_plus")
    assert r.outcome == "picked", r.reason
    (rnd, *_) = [p for p in r.plans if p["stage"] == "stage2"]
    servo_labels = {c["label"] for c in r.log.records if c.get("op") in ("servo", "servo_done")}
    assert "B" in servo_labels and not {"A", "C", "D"} & servo_labels
    # re-planned as the obstacles move, but never cut short by the settling threshold
    reach = max(np.hypot(*(p[:2] - np.array(rnd["A"][:2]))) for p in world.trace)
    assert reach > 0.8 * np.hypot(*rnd["drag"])


# --- perception beside the control loop ---------------------------------------------------

LATENCY = 0.11  # the paper's loop: near 9 FPS between grab and result


class GrabLog(FakePerception):
    """FakePerception that notes the time and tip of every grab."""

    def __init__(self, world):
        super().__init__(world)
        self.grabs = []

    def snapshot(self):
        self.grabs.append((self.w.t, self.w.tip()))
        return super().snapshot()


class Blocking(GrabLog):
    """The old loop: every look holds the caller for the latency (a blocking source)."""

    def snapshot(self):
        snap = super().snapshot()
        self.w.step(LATENCY)
        return snap


class Releases:
    """A LookStream that notes the time and tip at which each look is handed over."""

    def __init__(self, stream, world):
        self.s, self.w, self.released = stream, world, []

    def request(self):
        self.s.request()

    def poll(self):
        snap = self.s.poll()
        if snap is not None:
            self.released.append((snap.timestamp, self.w.t, self.w.tip()))
        return snap

    def snapshot(self):
        return self.s.snapshot()

    def set_target(self, track_id):
        self.s.set_target(track_id)


def run_streamed(world, method="hybrid", blocking=False):
    clock = FakeClock(world)
    robot = Robot(FakeArm(world), FakeGripper(world), None, clock, np.eye(4))
    source = Blocking(world) if blocking else GrabLog(world)
    perception = source if blocking else Releases(LatencyStream(source, clock, LATENCY), world)
    r = pick(robot, perception, 1, PickingConfig(method=method, scara=SCARA))
    assert not world.violations, world.violations[:3]
    return r, source, perception


def servo_steps(result):
    """(dt, |dqd| per joint) between consecutive commands of each servo, on the robot clock."""
    cmds = [c for c in result.log.records if c["kind"] == "command"]
    steps = []
    for a, b in zip(cmds, cmds[1:], strict=False):
        if a.get("op") == b.get("op") == "servo" and a["label"] == b["label"]:
            steps.append((b["t"] - a["t"], np.abs(np.subtract(b["qd"], a["qd"]))))
    return steps


@pytest.mark.parametrize("blocking", [False, True])
def test_servo_acceleration_stays_in_limits_over_the_real_period(blocking):
    world = World(TARGET, [berry(-0.015, 0.0, 0.1475)])  # a push: servos to P0 and P1
    r, _, _ = run_streamed(world, "hybrid", blocking)
    assert r.outcome == "picked", r.reason
    steps = servo_steps(r)
    amax = np.asarray(SCARA.max_accel)
    assert len(steps) > 5
    for dt, dqd in steps:
        assert np.all(dqd <= amax * dt + 1e-9), (dt, dqd)
    gaps = np.array([dt for dt, _ in steps])
    dt = PickingConfig().control.dt
    if blocking:  # each period waits for a look: the command may change by amax x 0.13 s
        assert gaps.min() == pytest.approx(dt + LATENCY)
        assert any(np.any(dqd > amax * dt * 1.5) for _, dqd in steps)
    else:  # the loop keeps its own period while the looks run beside it
        assert gaps == pytest.approx(np.full(len(gaps), dt))


def test_the_arm_keeps_moving_while_a_look_runs():
    world = World(TARGET, [berry(-0.015, 0.0, 0.1475)])
    r, source, stream = run_streamed(world, "hybrid")
    assert r.outcome == "picked", r.reason
    grabs = {t: tip for t, tip in source.grabs}
    moved = []
    for t_grab, t_out, tip in stream.released:  # the looks the servos polled
        assert t_out - t_grab >= LATENCY - 1e-9  # each result at least the latency after its grab
        moved.append(float(np.linalg.norm(tip - grabs[t_grab])))
    assert len(moved) >= 3
    assert max(moved) > 0.005  # the tip travelled > 5 mm between a look's grab and its result
    # and the servos acted on several looks, re-planned as they came
    servo_t = [c["t"] for c in r.log.records if c.get("op") == "servo"]
    assert len(servo_t) > 2 * len(stream.released)


def test_hybrid_single_look_looks_once_and_picks_with_hybrids_planner():
    obstacles = [berry(-0.015, 0.0, 0.1475), berry(-0.020, 0.005, 0.185), berry(0.0, 0.02, 0.225)]
    world = World(TARGET, obstacles)
    source = GrabLog(world)
    robot = Robot(FakeArm(world), FakeGripper(world), None, FakeClock(world), np.eye(4))
    r = pick(robot, source, 1, PickingConfig(method="hybrid_single_look", scara=SCARA))
    assert not world.violations
    assert r.outcome == "picked", r.reason
    assert len(source.grabs) == 1
    assert sum(x["kind"] == "snapshot" for x in r.log.records) == 1
    # hybrid's drag-push rounds (A -> B -> C -> D), not look_once's zig-zag
    rounds = [p for p in r.plans if p["stage"] in ("stage2", "stage3")]
    assert rounds and all({"A", "B", "C", "D"} <= set(p) for p in rounds)
    hybrid = run(World(TARGET, list(obstacles)), "hybrid")
    assert sum(x["kind"] == "snapshot" for x in hybrid.log.records) > 3


def test_a_driver_reading_nan_velocities_gets_no_command_the_pick_ends_refused():
    """The servo's limiting starts from the measured velocity: the guard in front of every
    driver refuses the NaN command that follows, stops the arm, and the pick ends there."""

    class NanVelocityArm(FakeArm):
        def joints(self):
            return JointState(self.w.q.copy(), np.full(3, np.nan), self.w.t)

        def command_velocity(self, qd):
            if not np.all(np.isfinite(qd)):
                self.w.violations.append(("non-finite", qd))
            super().command_velocity(qd)

    world = World(TARGET, [berry(0.0, 0.0, 0.14)])
    robot = Robot(NanVelocityArm(world), FakeGripper(world), None, FakeClock(world), np.eye(4))
    r = pick(robot, FakePerception(world), 1, PickingConfig(method="hybrid", scara=SCARA))
    assert not world.violations
    assert r.outcome == "refused" and "non-finite velocity" in r.reason
    assert "arm_refused" in names(r) and "retreat_failed" not in names(r)


# --- the recoveries on the scripted fake world ------------------------------------------------


@dataclass
class StickyWorld(World):
    """A berry that sticks to the fingers once inside: it rides up with the tip (its top 5 mm
    under it, so it never passes the cutter) until the gripper goes back under where its
    bottom hung, ``sticks`` times; then it hangs and enters as any berry."""

    sticks: int = 1
    hanging: Box3D | None = None
    stuck: bool = False

    def step(self, dt):
        super().step(dt)
        tip = self.tip()
        if self.hanging is None:
            self.hanging = self.target
        if self.stuck and tip[2] < self.hanging.bottom_z:
            self.stuck, self.target = False, self.hanging  # lowered: it drops back
        ride = self.inside() and tip[2] > self.hanging.top_z - 0.005
        if not self.stuck and self.sticks > 0 and ride:
            self.stuck, self.sticks = True, self.sticks - 1
        if self.stuck:
            c = np.array([tip[0], tip[1], tip[2] - 0.005 - self.hanging.size[2] / 2])
            self.target = Box3D(c, self.hanging.size)


def run_seen(world, method, perception, **cfg):
    robot = Robot(FakeArm(world), FakeGripper(world), None, FakeClock(world), np.eye(4))
    result = pick(robot, perception, 1, PickingConfig(method=method, scara=SCARA, **cfg))
    assert not world.violations, world.violations[:3]
    return result


def recoveries(result, name="recovery"):
    return [(e["recovery"], e["n"]) for e in result.events if e["name"] == name]


def test_a_berry_pushed_up_once_is_lowered_re_looked_and_picked():
    r = run(StickyWorld(TARGET, [], sticks=1), "hybrid_plus")
    assert r.outcome == "picked", r.reason
    assert recoveries(r) == [("pushed_up", 1)] and recoveries(r, "recovered") == [("pushed_up", 1)]
    (event,) = [e for e in r.events if e["name"] == "recovery"]
    t3 = next(e["t"] for e in r.events if e["name"] == "stage_entered" and e["stage"] == "stage3")
    seen = [s["target"] for s in r.log.records if s["kind"] == "snapshot" and s["t"] <= t3]
    top_at_start = seen[-1]["center_m"][2] + seen[-1]["size_m"][2] / 2  # as stage 3 began
    assert top_at_start <= TARGET.top_z + 1e-9  # riding on the fingers, 5 mm under the tip
    assert event["tip"][2] >= top_at_start + RecoveryConfig().pushed_up_travel - 1e-6
    assert (
        r.recoveries[0]["kind"] == "pushed_up" and "without the berry" in r.recoveries[0]["reason"]
    )
    # hybrid rises on with the berry on its fingers to the arm's limit
    h = run(StickyWorld(TARGET, [], sticks=1), "hybrid")
    assert h.outcome == "arm_limit" and recoveries(h) == []


def test_pushed_up_recovery_is_bounded_in_tries_and_time_and_can_be_switched_off():
    r = run(StickyWorld(TARGET, [], sticks=99), "hybrid_plus")
    assert recoveries(r) == [("pushed_up", 1), ("pushed_up", 2)]  # pushed_up_tries = 2
    assert "recovery_declined" in names(r) and r.outcome == "arm_limit"
    short = run(
        StickyWorld(TARGET, [], sticks=99), "hybrid_plus", recovery=RecoveryConfig(max_time=0.5)
    )
    assert recoveries(short) == [("pushed_up", 1)]  # the first took more than 0.5 s
    off = run(
        StickyWorld(TARGET, [], sticks=1), "hybrid_plus", recovery=RecoveryConfig(pushed_up=False)
    )
    assert recoveries(off) == [] and off.outcome == "arm_limit"


def test_an_ordinary_pick_runs_no_recovery():
    obstacles = [berry(-0.015, 0.0, 0.1475), berry(-0.020, 0.005, 0.185), berry(0.0, 0.02, 0.225)]
    r = run(World(TARGET, obstacles), "hybrid_plus")
    assert r.outcome == "picked" and recoveries(r) == [] and "recovery_declined" not in names(r)
    assert RecoveryConfig().pushed_up_travel > CUTTER


@dataclass
class SwallowingWorld(World):
    """Obstacle 0 is swallowed when the ring, within 32 mm of it, rises past its centre (a
    drag that fell short), ``swallows`` times: it then rides in the cavity, 20 mm under the
    tip, until the fingers open wide and the tip goes under its bottom (it drops back)."""

    swallows: int = 1
    hanging: Box3D | None = None
    held: bool = False

    def step(self, dt):
        super().step(dt)
        tip = self.tip()
        if self.hanging is None:
            self.hanging = self.obstacles[0]
        if self.held and self.opening > 0.02 and tip[2] < self.hanging.bottom_z:
            self.held = False
        d = float(np.hypot(*(tip[:2] - self.hanging.center[:2])))
        rising_past = self.hanging.center[2] < tip[2] < self.hanging.top_z + 0.01
        if not self.held and self.swallows > 0 and self.opening > 0 and d < 0.032 and rising_past:
            self.held, self.swallows = True, self.swallows - 1
        self.obstacles[0] = (
            Box3D(tip - np.array([0.0, 0.0, 0.02]), self.hanging.size)
            if self.held
            else self.hanging
        )


class HidingPerception(FakePerception):
    """The camera cannot see into the gripper: a held obstacle is not in the snapshot."""

    def snapshot(self):
        snap = super().snapshot()
        if not self.w.held:
            return snap
        kept = tuple(b for b in snap.obstacles if b.box is not self.w.obstacles[0])
        berries = tuple(b for b in snap.berries if b.box is not self.w.obstacles[0])
        return Snapshot(snap.timestamp, berries, target=snap.target, obstacles=kept)


def swallowing(swallows):
    # central obstacle 20 mm off the axis, held by the ring's rise (the fake does not drag it)
    world = SwallowingWorld(TARGET, [berry(-0.020, 0.0, 0.185)], swallows=swallows)
    return world, HidingPerception(world)


def test_a_swallowed_obstacle_is_released_and_the_target_picked_without_it():
    world, eyes = swallowing(1)
    r = run_seen(world, "hybrid_plus", eyes)
    assert recoveries(r) == [("captured", 1)], names(r)
    assert "vanished as the ring passed it" in r.recoveries[0]["reason"]
    assert r.outcome == "picked" and not world.held  # cut with nothing else in the gripper
    wide = [tip for wide, tip in world.opens if wide]
    assert wide and wide[0][2] > TARGET.top_z  # released where it was caught, then lowered
    h_world, h_eyes = swallowing(1)
    h = run_seen(h_world, "hybrid", h_eyes)
    assert h.outcome == "picked" and h_world.held  # hybrid cuts with the obstacle inside


def test_captured_recovery_is_bounded_and_can_be_switched_off():
    world, eyes = swallowing(99)
    r = run_seen(world, "hybrid_plus", eyes)
    assert recoveries(r) == [("captured", 1), ("captured", 2)]  # captured_tries = 2
    assert "recovery_declined" in names(r) and world.held
    world, eyes = swallowing(1)
    off = run_seen(world, "hybrid_plus", eyes, recovery=RecoveryConfig(captured=False))
    assert recoveries(off) == [] and world.held
    # with the recovery off no extra look is taken before the cut
    on_world, on_eyes = swallowing(0)
    on = run_seen(on_world, "hybrid_plus", on_eyes)
    off_world, off_eyes = swallowing(0)
    off0 = run_seen(off_world, "hybrid_plus", off_eyes, recovery=RecoveryConfig(captured=False))
    snaps = [sum(x["kind"] == "snapshot" for x in res.log.records) for res in (on, off0)]
    assert snaps[0] == snaps[1] + 1 and recoveries(on) == []
