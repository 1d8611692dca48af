"""The paper's hybrid visual control (Section 2.3, Fig. 7, Fig. 8) and hybrid_plus.

``hybrid``:

- stage 1, closed loop: servo to the newest P0 (re-planned from every snapshot) within 10 mm,
  then to the newest P1 (the target's newest bottom, no re-planning) within 5 mm, fingers
  closed; open there. Without a bottom obstacle: servo to P1,l and open (wide when isolated).
- stage 2, look-and-move: perceive, plan the lowest drag-push round still ahead, run
  A -> B -> C -> D open loop with the IR sensors polled; when no group is left, rise to the
  target's top. Done once the tip has passed the central layer (the target's newest top: a
  berry pushed up keeps stage 2 going). After ``max_rounds_stage2`` rounds of stages 2 and 3
  without the lower IR sensor ever seeing the berry, skip the target.
- stage 3, look-and-move as stage 2 in the top layer (k = 2), then rise step by step until the
  berry has passed the cutter or the arm's limit.

``hybrid_plus`` answers the paper's own failure analysis (Table 2, Section 3.2): after stage 1
it re-checks the bottom layer and pushes again when an obstacle has moved in (failure 4, "one
push"); it servos to a constant-velocity prediction of the target over the perception latency
(failure 3, "latency"); it servos the drag (A -> B) to a target re-planned from the newest
obstacles and plans with the obstacles' extents (failure 8, "inaccurate drag"). In stage 3 it
detects a berry pushed up on the fingers (failure 2) and, before cutting, a wrongly captured
obstacle, from its IR sensors and views (:mod:`strawpick.runtime.control.recovery`), and
answers each by lowering, looking again and separating again, bounded by
``PickingConfig.recovery``. With ``ControlConfig.visual_loop`` (the default; off in the
ablation ``hybrid_plus-no_loop``, which gives its earlier commands exactly) the loop is closed
in every stage where the target is the reference: the servos aim ahead of the predicted
target by their own lag (velocity feed-forward), rounds of stages 2 and 3 are planned from
the predicted target, and the rise to the target's top (stage 2) and the stage-3 rises are
servoed to its newest predicted vertical. Open loop stay: the pre-approach (a coarse move
under the plants, corrected by the servo), A (vertical), C and D of a drag-push round (their
re-planning chased the obstacles the gripper was pushing), the recoveries' drops and the
detach (nothing to follow once released or cut).

``hybrid_single_look`` is hybrid planned from its first look only (the ablation that separates
re-perception from the planner).

The servos poll the newest finished look (:meth:`~strawpick.runtime.control.eyes.Eyes.latest`)
every control period instead of waiting for one, so the arm's commands change at the control
rate while perception runs at its own; look-and-move rounds wait for a fresh look.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from strawpick.runtime.control.context import PickAbort, PickContext
from strawpick.runtime.control.eyes import View
from strawpick.runtime.control.motion import MotionBlocked, SensorWatch
from strawpick.runtime.control.policy import Policy
from strawpick.runtime.control.recovery import (
    Recover,
    RingPath,
    captured_reason,
    pushed_up_reason,
    widened,
)
from strawpick.runtime.planning.plan import DragPush, Stage1Plan
from strawpick.runtime.planning.push import low_point, plan_stage1
from strawpick.runtime.planning.stages import plan_central_rounds, plan_top_round
from strawpick.types import Box3D


class Hybrid(Policy):
    """The paper's method."""

    name = "hybrid"

    # --- hooks hybrid_plus and hybrid_single_look override -----------------------------------

    def look(self, ctx: PickContext) -> View:
        """A fresh look for planning (look-and-move: waited for)."""
        return ctx.eyes.look()

    def servo_view(self, ctx: PickContext) -> View:
        """The view a servo period acts on: the newest finished look, never waited for."""
        return ctx.eyes.latest()

    def target_of(self, ctx: PickContext, view: View) -> Box3D:
        """The target box the servo aims at (hybrid: the newest view's)."""
        return view.target

    def plan_target(self, ctx: PickContext, view: View) -> Box3D:
        """The target a look-and-move round of stages 2 and 3 is planned from and tested
        against (hybrid: the view's)."""
        return view.target

    def aimed(
        self, ctx: PickContext, view: View, point: np.ndarray
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """What a servo period commands for ``point``, planned from ``view``'s target
        (hybrid: the point itself; see :meth:`Motion.servo` for an (aim, reference) pair)."""
        return ctx.clip_z(point)

    def rise_to_top(self, ctx: PickContext, target: Box3D) -> SensorWatch:
        """Stage 2 with no drag left: rise to ``target``'s top on its vertical, open loop."""
        goal = ctx.clip_z(np.array([target.center[0], target.center[1], target.top_z]))
        return ctx.motion.move_to(goal, "rise")

    def run_round(
        self, ctx: PickContext, rnd: DragPush, target: Box3D, view: View, z_done: float
    ) -> SensorWatch:
        """A -> B -> C -> D open loop (the paper's look-and-move); ``target`` is the one the
        round was planned from."""
        points = [ctx.clip_z(p) for p in rnd.points()]
        return ctx.motion.move_through(points, ["A", "B", "C", "D"])

    # --- stage 1 -------------------------------------------------------------------------------

    def plan1(self, ctx: PickContext, target: Box3D, view: View) -> Stage1Plan:
        return plan_stage1(target, view.obstacles, ctx.cfg.gripper, ctx.planner)

    def stage1(self, ctx: PickContext) -> None:
        view = self.look(ctx)
        plan = self.plan1(ctx, self.target_of(ctx, view), view)
        ctx.record_plan(plan)
        ctx.log.event("stage1", "mode", mode=plan.mode)
        self.pre_approach(ctx, plan.P0 if plan.P0 is not None else plan.P1)
        self.push_and_open(ctx, plan)

    def push_and_open(self, ctx: PickContext, plan: Stage1Plan) -> None:
        """The closed-loop reach of P0 and P1 (or P1,l), then the fingers open."""
        c = ctx.cfg.control
        if plan.mode == "push":
            last: dict[str, object] = {"P0": plan.P0, "view": None}

            def goal_p0() -> np.ndarray | tuple[np.ndarray, np.ndarray]:
                view = self.servo_view(ctx)
                if view is not last["view"]:  # re-plan once per new look
                    last["view"] = view
                    newest = self.plan1(ctx, self.target_of(ctx, view), view)
                    if newest.P0 is not None:  # the bottom may have cleared: keep the last P0
                        last["P0"] = newest.P0
                p0 = last["P0"]
                assert isinstance(p0, np.ndarray)
                return self.aimed(ctx, view, p0)

            ctx.sensed(ctx.motion.servo(goal_p0, c.p0_threshold, "P0"))
            ctx.log.event("stage1", "reached", point="P0", tip=ctx.motion.tip())

            def goal_p1() -> np.ndarray | tuple[np.ndarray, np.ndarray]:
                view = self.servo_view(ctx)
                t = self.target_of(ctx, view)
                off = ctx.planner.offset_push
                return self.aimed(ctx, view, t.bottom_center - np.array([0.0, 0.0, off]))

            ctx.sensed(ctx.motion.servo(goal_p1, c.p1_threshold, "P1"))
        else:

            def goal_low() -> np.ndarray | tuple[np.ndarray, np.ndarray]:
                view = self.servo_view(ctx)
                t = self.target_of(ctx, view)
                return self.aimed(ctx, view, low_point(t, ctx.planner))

            ctx.sensed(ctx.motion.servo(goal_low, c.p1_threshold, "P1l"))
        ctx.log.event("stage1", "reached", point="P1", tip=ctx.motion.tip())
        ctx.motion.open(wide=plan.open_wide)

    # --- stage 2 -------------------------------------------------------------------------------

    def stage2(self, ctx: PickContext) -> None:
        """Look-and-move through the central layer, until the tip passes the target's top."""
        c, pl = ctx.cfg.control, ctx.planner
        z_done = -np.inf
        while True:
            view = self.look(ctx)
            target = self.plan_target(ctx, view)
            tip = ctx.motion.tip()
            if tip[2] >= target.top_z - c.p1_threshold:
                ctx.log.event("stage2", "passed_layer", tip=tip, berry_inside=ctx.berry_seen)
                return
            self.before_round(ctx)
            if tip[2] >= ctx.z_max() - 1e-4:
                ctx.log.event("stage2", "arm_limit", tip=tip)
                raise PickAbort("arm_limit", "the arm's vertical limit in the central layer")
            ctx.rounds["stage2"] += 1
            rounds = plan_central_rounds(
                target, view.obstacles, ctx.cfg.gripper, pl, float(tip[2]), z_done
            )
            if rounds:
                rnd = rounds[0]
                ctx.record_plan(rnd)
                ctx.log.event("stage2", "round", n=ctx.rounds["stage2"], action="drag_push")
                ctx.sensed(self.run_round(ctx, rnd, target, view, z_done))
                z_done = rnd.end_z
                continue
            ctx.log.event("stage2", "round", n=ctx.rounds["stage2"], action="rise")
            ctx.sensed(self.rise_to_top(ctx, target))

    def before_round(self, ctx: PickContext) -> None:
        """The paper's skip rule, over stages 2 and 3: after ``max_rounds_stage2`` rounds
        without the lower IR sensor ever seeing the berry, skip the target."""
        watch = SensorWatch()
        ctx.motion.poll(watch)
        ctx.sensed(watch)
        if ctx.berry_seen:
            return
        limit = ctx.cfg.control.max_rounds_stage2
        if ctx.blind_rounds >= limit:
            ctx.log.event(ctx.stage, "skip", rounds=ctx.blind_rounds)
            raise PickAbort("skipped", f"no berry inside after {limit} rounds")
        ctx.blind_rounds += 1

    # --- stage 3 -------------------------------------------------------------------------------

    def stage3(self, ctx: PickContext) -> None:
        z_done = -np.inf
        for _ in range(ctx.cfg.control.max_rounds_stage3):
            view = self.look(ctx)
            target = self.plan_target(ctx, view)
            tip = ctx.motion.tip()
            rnd = plan_top_round(
                target, view.obstacles, ctx.cfg.gripper, ctx.planner, float(tip[2]), z_done
            )
            if rnd is None:
                break
            self.before_round(ctx)
            ctx.rounds["stage3"] += 1
            ctx.record_plan(rnd)
            ctx.log.event("stage3", "round", n=ctx.rounds["stage3"], action="drag_push")
            ctx.sensed(self.run_round(ctx, rnd, target, view, z_done))
            z_done = rnd.end_z
            if self.passed_cutter(ctx):
                return
        view = self.look(ctx)
        self.rise_until_cut(ctx, self.plan_target(ctx, view).center[:2])


class HybridPlus(Hybrid):
    """hybrid + bottom re-check and re-push, motion prediction, closed-loop drag."""

    name = "hybrid_plus"

    def __init__(self) -> None:
        self.start_box: Box3D | None = None  # the target as the current stage-3 try began
        self.path = RingPath()  # the obstacles the rising ring passes (captured check)
        self.rise_z: float | None = None  # the last stage-3 rise's reference height

    def predict_at(self, ctx: PickContext, view: View) -> float:
        """When the target is predicted for: ahead of the frame's grab by the perception
        latency, and at least to now (a view the servo polls ages while the next look runs),
        on the snapshots' own clock."""
        horizon = max(ctx.cfg.control.predict_horizon, ctx.eyes.latency)
        return max(view.timestamp + horizon, ctx.robot.clock.now())

    def target_of(self, ctx: PickContext, view: View) -> Box3D:
        at = self.predict_at(ctx, view)
        return ctx.eyes.predicted(view, at, self.max_shift(ctx))

    def max_shift(self, ctx: PickContext) -> float:
        """The cap on a prediction: ``predict_max_shift`` in stage 1, and with the visual
        loop at most ``loop_max_shift`` from stage 2 on, where the target hangs in the ring
        and its measured motion is mostly the gripper's push (a berry that jumps as the
        fingers touch it must not send the ring after the jump)."""
        c = ctx.cfg.control
        if c.visual_loop and ctx.stage in ("stage2", "stage3"):
            return min(c.predict_max_shift, c.loop_max_shift)
        return c.predict_max_shift

    # --- the closed visual loop (ControlConfig.visual_loop) -----------------------------

    def plan_target(self, ctx: PickContext, view: View) -> Box3D:
        """With the visual loop, rounds are planned from the predicted target too."""
        if not ctx.cfg.control.visual_loop:
            return view.target
        return self.target_of(ctx, view)

    def lead(self, ctx: PickContext, view: View) -> np.ndarray:
        """(3,) how far the target moves over the servo's own lag, 1 / gain [s]: a
        proportional servo tracking a target at constant velocity v trails it by v / gain,
        so aiming that far ahead of it cancels the trail (velocity feed-forward)."""
        c, cap = ctx.cfg.control, self.max_shift(ctx)
        at = self.predict_at(ctx, view)
        ahead = ctx.eyes.predicted(view, at + 1.0 / c.gain, cap)
        return ahead.center - ctx.eyes.predicted(view, at, cap).center

    def aimed(
        self, ctx: PickContext, view: View, point: np.ndarray, vertical: bool = True
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """With the visual loop: (``point`` + :meth:`lead`, ``point``), the servo settling on
        the point itself; else hybrid's. ``vertical`` False leads horizontally only (a rise
        whose height is not the target's)."""
        if not ctx.cfg.control.visual_loop:
            return super().aimed(ctx, view, point)
        lead = self.lead(ctx, view)
        if not vertical:
            lead[2] = 0.0
        return ctx.clip_z(point + lead), ctx.clip_z(point)

    def follow(
        self,
        ctx: PickContext,
        point_of: Callable[[View, Box3D], np.ndarray],
        label: str,
    ) -> SensorWatch:
        """A rise servoed to ``point_of`` (the newest view and its predicted target) every
        period, led horizontally only (a berry's swing is all but horizontal, and a vertical
        velocity is the fingers' push), done within ``waypoint_threshold`` of it.

        The height is a ramp at the open-loop moves' vertical speed (``speed_scale`` x the
        arm's), led by its own speed over the servo's lag as the target is, so the rise takes
        about as long as the open-loop move it replaces (a proportional servo to a step slows
        as it closes in); once the ramp has reached the point the aim is ``p1_threshold``
        above it, so the tip rises through the last millimetres at speed. Given up after
        ``waypoint_timeout`` past the ramp's duration (the next round looks again); a servo
        that gave up having moved less than ``stall_distance`` is blocked, as an open-loop
        move would be."""
        c, clock = ctx.cfg.control, ctx.robot.clock
        speed = c.speed_scale * float(ctx.cfg.scara.max_speed[2])
        start, t0 = ctx.motion.tip(), clock.now()
        last: list[np.ndarray] = []

        def goal() -> tuple[np.ndarray, np.ndarray]:
            view = self.servo_view(ctx)
            out = self.aimed(ctx, view, point_of(view, self.target_of(ctx, view)), False)
            assert isinstance(out, tuple)  # follow runs with the visual loop only
            aim, ref = out[0].copy(), out[1]
            ramp = float(start[2]) + speed * (clock.now() - t0)
            aim[2] = ramp + speed / c.gain if ramp < ref[2] else ref[2] + c.p1_threshold
            last[:] = [ref]
            return ctx.clip_z(aim), ref

        assert ctx.eyes.view is not None  # every stage looks before it moves
        first = point_of(ctx.eyes.view, self.target_of(ctx, ctx.eyes.view))
        give_up = c.waypoint_timeout + max(0.0, float(first[2] - start[2])) / speed
        watch = ctx.motion.servo(goal, c.waypoint_threshold, label, give_up)
        tip = ctx.motion.tip()
        if ctx.motion.gave_up and float(np.linalg.norm(tip - start)) < c.stall_distance:
            ctx.log.event(ctx.stage, "blocked", label=label, tip=tip)
            raise MotionBlocked(f"servo {label!r} blocked at {np.round(tip, 4).tolist()}")
        if last and last[0][2] >= ctx.z_max() - 1e-9 and tip[2] < ctx.z_max() - 1e-4:
            # at the arm's vertical limit the servo's threshold leaves it short of the limit
            # the stages test for: the last millimetres open loop
            watch = watch.merge(ctx.motion.move_to(last[0], label))
        return watch

    def rise_to_top(self, ctx: PickContext, target: Box3D) -> SensorWatch:
        """With the visual loop, the rise is servoed (:meth:`follow`) on the newest predicted
        target's vertical to its newest seen top, never above the top this round's look saw
        (a berry riding up on the fingers lifts its own top, and chasing it would lift it on:
        the next round looks again, as hybrid's does) nor below the tip (a top that sank as
        the fingers touched it is passed, not followed down)."""
        if not ctx.cfg.control.visual_loop:
            return super().rise_to_top(ctx, target)

        def point_of(view: View, t: Box3D) -> np.ndarray:
            tip_z = float(ctx.motion.tip()[2])
            z = max(min(float(view.target.top_z), float(target.top_z)), tip_z)
            return np.array([t.center[0], t.center[1], z])

        return self.follow(ctx, point_of, "rise")

    def rise(self, ctx: PickContext, goal: np.ndarray) -> SensorWatch:
        """With the visual loop, a stage-3 rise is servoed (:meth:`follow`) to ``goal``'s
        height on the newest predicted target's vertical (the camera mostly loses the berry
        inside the gripper: then its last known position); the lead is horizontal only. The
        height a rise stopped short of (within the threshold) is carried into the next one,
        so the rises keep ``step_z`` apart."""
        if not ctx.cfg.control.visual_loop:
            return super().rise(ctx, goal)
        tip_z = float(ctx.motion.tip()[2])
        last = tip_z if self.rise_z is None else self.rise_z
        short = float(np.clip(last - tip_z, 0.0, ctx.cfg.control.waypoint_threshold))
        z = min(float(goal[2]) + short, ctx.z_max())
        self.rise_z = z
        return self.follow(ctx, lambda view, t: np.array([t.center[0], t.center[1], z]), "rise")

    def stage1(self, ctx: PickContext) -> None:
        super().stage1(ctx)
        for _ in range(ctx.cfg.control.max_repush):
            view = self.look(ctx)
            plan = self.plan1(ctx, self.target_of(ctx, view), view)
            if plan.mode != "push":
                return
            ctx.rounds["stage1"] += 1
            ctx.log.event("stage1", "repush", n=ctx.rounds["stage1"], obstacles=plan.obstacles)
            ctx.record_plan(plan)
            ctx.motion.close()
            assert plan.P0 is not None
            # straight down, then out along the entrance (the push path backwards) under P0,
            # so the closed fingers come at the obstacle from the side again
            drop = np.array([0.0, 0.0, ctx.cfg.control.repush_drop])
            ctx.motion.move_to(ctx.clip_z(ctx.motion.tip() - drop), "repush_down")
            ctx.motion.move_to(ctx.clip_z(plan.P0 - drop), "repush_below")
            self.push_and_open(ctx, plan)

    # --- failure detection and recovery (stage 3) ---------------------------------------

    def stage3(self, ctx: PickContext) -> None:
        """hybrid's stage 3, watched for a pushed-up berry (while rising) and a wrongly
        captured obstacle (before the cut); each answered by :meth:`recover` while the
        recovery config allows it, after which stage 3 runs again."""
        while True:
            assert ctx.eyes.view is not None  # stage 1 looked
            self.start_box = ctx.eyes.view.target  # the target as stage 3 begins
            self.rise_z = None
            try:
                super().stage3(ctx)
            except Recover as pushed_up:
                self.recover(ctx, pushed_up)
                continue
            captured = self.captured(ctx)
            if captured is None:
                return
            self.recover(ctx, captured)

    def look(self, ctx: PickContext) -> View:
        """A fresh look that also keeps the ring's path (:class:`RingPath`) from stage 2 on."""
        view = ctx.eyes.look()
        if ctx.stage in ("stage2", "stage3") and ctx.recovery.enabled("captured"):
            self.path.update(ctx.motion.tip(), view, self.ring_radius(ctx))
        return view

    def ring_radius(self, ctx: PickContext) -> float:
        return ctx.cfg.gripper.r_gri + ctx.cfg.recovery.ring_margin

    def before_rise(self, ctx: PickContext) -> None:
        ledger, rc = ctx.recovery, ctx.cfg.recovery
        if not ledger.enabled("pushed_up"):
            return
        tip = ctx.motion.tip()
        assert self.start_box is not None  # set as stage 3 began
        reason = pushed_up_reason(tip, self.start_box.top_z, False, rc.pushed_up_travel)
        if reason is None:
            return
        if ledger.allowed("pushed_up"):
            raise Recover("pushed_up", reason)
        ledger.declined(ctx.stage, "pushed_up", reason)  # rise further, as hybrid does

    def captured(self, ctx: PickContext) -> Recover | None:
        """A fresh look before the cut: is something other than the target in the gripper?"""
        ledger = ctx.recovery
        if not ledger.enabled("captured"):
            return None
        ring = self.ring_radius(ctx)
        tip = ctx.motion.tip()
        state = ctx.motion.poll(SensorWatch())
        inside = state.berry_inside or state.passed_cutter
        reason = None
        for _ in range(2):  # a berry the camera missed once is not yet gone: a second look
            view = self.look(ctx)
            vanished = self.path.vanished(tip, view, ring)
            reason = captured_reason(tip, view, ring, inside, vanished)
            if reason is None or not vanished:
                break
        if reason is None:
            return None
        if not ledger.allowed("captured"):
            ledger.declined(ctx.stage, "captured", reason)
            return None
        return Recover("captured", reason)

    def recover(self, ctx: PickContext, failure: Recover) -> None:
        """Lower (wide open for a captured berry, so it drops out) under the target's bottom,
        wait for the berries to settle, and separate again: stage 2 re-planned from a fresh
        look (stage 3 follows in :meth:`stage3`)."""
        rc, ledger = ctx.cfg.recovery, ctx.recovery
        tip = ctx.motion.tip()
        assert self.start_box is not None  # set as stage 3 began
        ledger.begin(ctx.stage, failure.kind, failure.reason, tip)
        try:
            release = failure.kind == "captured"
            if release:
                ctx.motion.open(wide=True)
            z = min(float(tip[2]), self.start_box.bottom_z - rc.pushed_up_drop)
            ctx.motion.move_to(ctx.clip_z(np.array([tip[0], tip[1], z])), "recover_down")
            ctx.robot.clock.sleep(rc.settle_s)
            if release:
                ctx.motion.open(wide=False)
            ctx.watch = SensorWatch()  # the readings before the recovery no longer hold
            self.path = RingPath()
            # the same drag again would capture the same berry: drag farther and keep a
            # wider berth from here on
            ctx.planner = widened(ctx.planner, rc.drag_gain, rc.delta_gain)
            self.stage2(ctx)
        finally:
            ledger.end(ctx.stage, failure.kind)

    def run_round(
        self, ctx: PickContext, rnd: DragPush, target: Box3D, view: View, z_done: float
    ) -> SensorWatch:
        """The drag closed loop: A open loop (a vertical move); B servoed to the drag target
        re-planned every period from the newest obstacles around the round's starting target
        (the target itself moves with the gripper during the drag, so it cannot be the
        reference; when the newest look needs no drag any more, the last B is kept); then C
        above the B actually reached and D on the centre line, open loop. Re-planning C and D
        as well chased obstacles that the gripper itself was pushing, so only B is closed."""
        c = ctx.cfg.control
        target0, tip_z0 = target, float(rnd.A[2])
        for p in rnd.points():
            ctx.motion.solve(ctx.clip_z(p), "check")  # refuse before moving
        watch = ctx.motion.move_to(ctx.clip_z(rnd.A), "A")
        last = {"B": rnd.B}

        def goal_b() -> np.ndarray:
            newest = self.replan(ctx, rnd.layer, target0, self.servo_view(ctx), tip_z0, z_done)
            if newest is not None:
                last["B"] = newest.B
            return ctx.clip_z(last["B"])

        # a short drag (a few mm) must not count as reached before it starts
        threshold = min(c.waypoint_threshold, max(5e-4, 0.1 * float(np.hypot(*rnd.drag))))
        watch = watch.merge(ctx.motion.servo(goal_b, threshold, "B", c.waypoint_timeout))
        tip = ctx.motion.tip()
        cp = ctx.clip_z(np.array([tip[0], tip[1], rnd.C[2]]))
        return watch.merge(ctx.motion.move_through([cp, ctx.clip_z(rnd.D)], ["C", "D"]))

    def replan(
        self, ctx: PickContext, layer: str, target: Box3D, view: View, tip_z: float, z_done: float
    ) -> DragPush | None:
        g, pl = ctx.cfg.gripper, ctx.planner
        if layer == "top":
            return plan_top_round(target, view.obstacles, g, pl, tip_z, z_done)
        rounds = plan_central_rounds(target, view.obstacles, g, pl, tip_z, z_done)
        return rounds[0] if rounds else None


class HybridSingleLook(Hybrid):
    """hybrid's planner and stages from one look: the ablation of re-perception.

    The first look of stage 1 is the only one: the servos aim at points planned from it (so
    they reach fixed points), and every round of stages 2 and 3 is planned from it as the
    tip rises, as hybrid would plan them from a scene that never changed. The IR sensors and
    the skip rule work as in hybrid. Against look_once this isolates the planner (drag-push vs
    zig-zag); against hybrid, re-perception."""

    name = "hybrid_single_look"

    def __init__(self) -> None:
        self.first: View | None = None

    def look(self, ctx: PickContext) -> View:
        if self.first is None:
            self.first = ctx.eyes.look()
        return self.first

    def servo_view(self, ctx: PickContext) -> View:
        return self.look(ctx)
