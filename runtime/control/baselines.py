"""The two baselines the paper's method is compared with, both open loop from one look.

``direct``: no separation. Under the target to P1,l, open, rise to the target's top, rise on
until the berry has passed the cutter, close, detach.

``look_once``: the previous method (Xiong et al., 2020a) the paper improves on. One look at the
start plans every layer (:func:`~strawpick.runtime.planning.zigzag.plan_look_once`): a zig-zag
push in the bottom layer with the fingers closed, open at P1 (P1,l without a bottom obstacle),
an upward zig-zag push through the central layer, an in-hand drag in the top layer, then the
rise until the berry has passed the cutter. No re-perception, no round limit.
"""

from __future__ import annotations

import numpy as np

from strawpick.runtime.control.context import PickContext
from strawpick.runtime.control.eyes import View
from strawpick.runtime.control.policy import Policy
from strawpick.runtime.planning.plan import Stage1Plan
from strawpick.runtime.planning.push import low_point
from strawpick.runtime.planning.zigzag import LookOncePlan, plan_look_once


class Direct(Policy):
    name = "direct"

    def __init__(self) -> None:
        self.view: View | None = None

    def stage1(self, ctx: PickContext) -> None:
        self.view = ctx.eyes.look()
        p1l = low_point(self.view.target, ctx.planner)
        ctx.record_plan(Stage1Plan("direct", None, p1l, None))
        self.pre_approach(ctx, p1l)
        ctx.sensed(ctx.motion.move_to(ctx.clip_z(p1l), "P1l"))
        ctx.motion.open(wide=False)

    def stage2(self, ctx: PickContext) -> None:
        assert self.view is not None
        t = self.view.target
        goal = ctx.clip_z(np.array([t.center[0], t.center[1], t.top_z]))
        ctx.rounds["stage2"] += 1
        ctx.sensed(ctx.motion.move_to(goal, "rise"))

    def stage3(self, ctx: PickContext) -> None:
        assert self.view is not None
        self.rise_until_cut(ctx, self.view.target.center[:2])


class LookOnce(Policy):
    name = "look_once"

    def __init__(self) -> None:
        self.plan: LookOncePlan | None = None
        self.xy: np.ndarray | None = None

    def stage1(self, ctx: PickContext) -> None:
        view = ctx.eyes.look()
        self.xy = view.target.center[:2].copy()
        self.plan = plan_look_once(view.target, view.obstacles, ctx.cfg.gripper, ctx.planner)
        ctx.record_plan(self.plan.stage1)  # the stage-1 record every method has first
        ctx.record_plan(self.plan)
        ctx.log.event("stage1", "mode", mode=self.plan.stage1.mode)
        points = [ctx.clip_z(p) for p in self.plan.approach]
        self.pre_approach(ctx, points[0])
        labels = [f"zigzag{i}" for i in range(len(points))]
        ctx.sensed(ctx.motion.move_through(points, labels))
        ctx.motion.open(wide=self.plan.stage1.open_wide)

    def stage2(self, ctx: PickContext) -> None:
        assert self.plan is not None
        points = [ctx.clip_z(p) for p in self.plan.central]
        ctx.rounds["stage2"] += 1
        ctx.sensed(ctx.motion.move_through(points, [f"zigzag{i}" for i in range(len(points))]))

    def stage3(self, ctx: PickContext) -> None:
        assert self.plan is not None and self.xy is not None
        if self.plan.top:
            points = [ctx.clip_z(p) for p in self.plan.top]
            ctx.rounds["stage3"] += 1
            ctx.sensed(ctx.motion.move_through(points, ["A", "B", "C"][: len(points)]))
            self.xy = np.asarray(points[-1][:2])
        self.rise_until_cut(ctx, self.xy)
