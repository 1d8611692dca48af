"""The steps every picking policy shares: approach from below, rise until the berry has passed
the cutter, close and detach, and retreat after an abort.

A policy is a class with one method per stage (``stage1``, ``stage2``, ``stage3``, ``detach``),
each taking the :class:`~strawpick.runtime.control.context.PickContext`; the state machine
(:mod:`strawpick.runtime.control.state_machine`) calls them in order.
"""

from __future__ import annotations

import numpy as np

from strawpick.runtime.control.context import PickAbort, PickContext
from strawpick.runtime.control.motion import SensorWatch


class Policy:
    """Shared steps; subclasses implement the stages that differ."""

    name = "base"

    def stage1(self, ctx: PickContext) -> None:
        raise NotImplementedError

    def stage2(self, ctx: PickContext) -> None:
        raise NotImplementedError

    def stage3(self, ctx: PickContext) -> None:
        raise NotImplementedError

    def before_round(self, ctx: PickContext) -> None:
        """Called before every look-and-move round of stages 2 and 3 (and every stage-3 rise);
        the baselines have no round limit."""

    def before_rise(self, ctx: PickContext) -> None:
        """Called before every stage-3 rise of :meth:`rise_until_cut` once the berry has not
        passed the cutter (hybrid_plus detects a pushed-up berry here)."""

    # --- shared steps ------------------------------------------------------------------------

    def pre_approach(self, ctx: PickContext, first: np.ndarray) -> None:
        """Close the fingers and move, open loop, to ``approach_below`` under the first point,
        so the last approach is a vertical rise (Fig. 6(a)). An arm that starts higher first
        goes straight down, so it never sweeps sideways through the plants."""
        if ctx.robot.gripper.state().opening_radius > 0:
            ctx.motion.close()
        below = ctx.clip_z(np.asarray(first) - np.array([0.0, 0.0, ctx.cfg.control.approach_below]))
        ctx.motion.solve(below, "pre_approach")  # refuse before any motion
        tip = ctx.motion.tip()
        if tip[2] > below[2] + 1e-3:
            ctx.motion.move_to(np.array([tip[0], tip[1], below[2]]), "descend")
        ctx.motion.move_to(below, "pre_approach")
        ctx.retreat_z = float(below[2])

    def rise_until_cut(self, ctx: PickContext, xy: np.ndarray) -> None:
        """Stage 3 without obstacles: rise ``step_z`` at a time on the vertical through ``xy``
        until the upper IR sensor sees the berry past the cutter, or the arm's vertical limit
        (then :class:`PickAbort` "arm_limit": closing would cut the fruit); "skipped" when
        ``max_rounds_stage3`` rises did not get there."""
        step = ctx.planner.step_z
        for _ in range(ctx.cfg.control.max_rounds_stage3):
            if self.passed_cutter(ctx):
                return
            self.before_rise(ctx)
            tip = ctx.motion.tip()
            if tip[2] >= ctx.z_max() - 1e-4:
                break
            self.before_round(ctx)
            ctx.rounds["stage3"] += 1
            ctx.log.event(ctx.stage, "round", n=ctx.rounds["stage3"], action="rise")
            goal = ctx.clip_z(np.array([xy[0], xy[1], tip[2] + step]))
            ctx.sensed(self.rise(ctx, goal))
        if self.passed_cutter(ctx):
            return
        tip = ctx.motion.tip()
        if tip[2] < ctx.z_max() - 1e-4:
            n = ctx.cfg.control.max_rounds_stage3
            ctx.log.event(ctx.stage, "skip", rounds=n, tip=tip)
            raise PickAbort("skipped", f"the berry had not passed the cutter after {n} rises")
        ctx.log.event(ctx.stage, "arm_limit", tip=tip)
        raise PickAbort("arm_limit", "the berry had not passed the cutter at the arm's limit")

    def rise(self, ctx: PickContext, goal: np.ndarray) -> SensorWatch:
        """One stage-3 rise of :meth:`rise_until_cut` to ``goal`` (3,): open loop here;
        hybrid_plus follows the target's newest position on the way."""
        return ctx.motion.move_to(goal, "rise")

    def passed_cutter(self, ctx: PickContext) -> bool:
        """The upper IR sensor sees the berry now (a reading during the last move counts too)."""
        watch = SensorWatch()
        ctx.motion.poll(watch)
        return watch.passed_cutter or ctx.watch.passed_cutter

    def detach(self, ctx: PickContext) -> None:
        """Close the fingers (cutting the peduncle) and move down ``detach_down`` (Fig. 6(h))."""
        state = ctx.robot.gripper.state()
        ctx.log.event(ctx.stage, "cut", passed_cutter=state.passed_cutter, tip=ctx.motion.tip())
        ctx.motion.close()
        down = ctx.motion.tip() - np.array([0.0, 0.0, ctx.cfg.control.detach_down])
        ctx.motion.move_to(ctx.clip_z(down), "detach")

    def retreat(self, ctx: PickContext) -> None:
        """After an abort: straight down (the fingers stay as they are, so nothing is clamped)
        to the pre-approach height, then close. Nothing moves when the arm never left its
        start (the first motion was refused)."""
        if ctx.retreat_z is None:
            return
        tip = ctx.motion.tip()
        goal = np.array([tip[0], tip[1], min(ctx.retreat_z, tip[2])])
        ctx.motion.move_to(ctx.clip_z(goal), "retreat")
        ctx.motion.close()
