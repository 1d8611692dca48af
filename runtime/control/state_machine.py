"""The picking state machine: stage 1 -> stage 2 -> stage 3 -> detach, with a named policy.

:func:`pick` runs one target through the stages of the policy that ``PickingConfig.method``
names (the table :data:`POLICIES`), and turns every way a pick can end into a
:class:`~strawpick.runtime.control.context.PickResult`:

    stage1 ─► stage2 ─► stage3 ─► detach ─► picked
       │         │         │
       │         ├─ 5 rounds (stages 2-3) without the berry inside ─► skipped
       │         └─ workspace ends (or arm blocked) ─┬─► arm_limit
       │                   └─ not past the cutter ───┘
       └─ a point outside the workspace ─► unreachable (nothing commanded)

Every command reaches the arm through a :class:`~strawpick.runtime.safety.GuardedArm` (the
robot is wrapped by :func:`pick` and :func:`harvest` unless it already is): a command outside
the arm's limits is refused, the arm stopped, and the pick ends "refused" with no retreat.
A pick that does not end "picked" or "refused" retreats straight down and closes the
fingers. The log (JSONL, see :mod:`strawpick.runtime.control.picklog`) is appended to
``PickingConfig.log_path`` when one is set. :func:`harvest` picks every reachable ripe berry
in view, in the order of :func:`~strawpick.runtime.control.selection.select_target`, going
home in between.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from types import MappingProxyType

import numpy as np

from strawpick.runtime.control.baselines import Direct, LookOnce
from strawpick.runtime.control.context import STAGES, PickAbort, PickContext, PickResult
from strawpick.runtime.control.eyes import TargetNotFound
from strawpick.runtime.control.hybrid import Hybrid, HybridPlus, HybridSingleLook
from strawpick.runtime.control.kinematics import Unreachable, forward, inverse
from strawpick.runtime.control.motion import MotionBlocked, MotionTimeout
from strawpick.runtime.control.policy import Policy
from strawpick.runtime.control.selection import select_target
from strawpick.runtime.hardware import PerceptionSource, Robot
from strawpick.runtime.picking_config import PickingConfig
from strawpick.runtime.safety import CommandRefused, guarded_robot

#: method name -> policy factory (a fresh policy per pick: policies keep per-pick state).
POLICIES: Mapping[str, Callable[[], Policy]] = MappingProxyType(
    {
        "direct": Direct,
        "look_once": LookOnce,
        "hybrid_single_look": HybridSingleLook,
        "hybrid": Hybrid,
        "hybrid_plus": HybridPlus,
    }
)


def _run_stages(ctx: PickContext, policy: Policy) -> tuple[str, str]:
    """(outcome, reason) of running every stage."""
    try:
        for stage in STAGES:
            ctx.enter(stage)
            getattr(policy, stage)(ctx)
            ctx.leave(stage)
        return "picked", "detached"
    except PickAbort as abort:
        return abort.outcome, abort.reason
    except Unreachable as exc:
        outcome = "unreachable" if ctx.stage == "stage1" else "arm_limit"
        ctx.log.event(ctx.stage, outcome, reason=str(exc))
        return outcome, str(exc)
    except TargetNotFound as exc:
        return "target_not_found", str(exc)
    except MotionBlocked as exc:
        # above the target the working space ends where the arm is held (the table, a branch)
        return ("timeout" if ctx.stage == "stage1" else "arm_limit"), str(exc)
    except MotionTimeout as exc:
        return "timeout", str(exc)
    except CommandRefused as exc:
        ctx.log.event(ctx.stage, "arm_refused", reason=str(exc))
        return "refused", str(exc)


def pick(
    robot: Robot, perception: PerceptionSource, target_id: int, config: PickingConfig
) -> PickResult:
    """Pick the berry with track id ``target_id`` with the policy ``config.method``."""
    if config.method not in POLICIES:
        raise ValueError(f"PickingConfig.method: unknown policy {config.method!r}")
    robot = guarded_robot(robot, config.scara, config.control.dt)
    policy = POLICIES[config.method]()
    ctx = PickContext(robot, perception, target_id, config)
    perception.set_target(target_id)
    t0 = robot.clock.now()
    ctx.log.event("approach", "pick_started", target_id=target_id, method=config.method)
    outcome, reason = _run_stages(ctx, policy)
    ctx.log.event(ctx.stage, "pick_ended", outcome=outcome, reason=reason)
    if outcome not in ("picked", "target_not_found", "refused"):
        try:
            policy.retreat(ctx)
        except (Unreachable, MotionTimeout, CommandRefused) as exc:
            ctx.log.event(ctx.stage, "retreat_failed", reason=str(exc))
    perception.set_target(None)
    result = PickResult(
        target_id=target_id,
        method=config.method,
        outcome=outcome,
        stage=ctx.stage,
        reason=reason,
        rounds={**ctx.rounds, "without_berry": ctx.blind_rounds},
        plans=list(ctx.plans),
        events=ctx.log.events(),
        duration_s=float(robot.clock.now() - t0),
        log=ctx.log,
        recoveries=list(ctx.recovery.history),
    )
    if config.log_path is not None:
        ctx.log.add("result", **result.to_dict())
        ctx.log.write_jsonl(config.log_path)
    return result


def harvest(
    robot: Robot, perception: PerceptionSource, config: PickingConfig, max_picks: int = 50
) -> list[PickResult]:
    """Pick every selectable berry in view, one after another, returning home in between.

    A target is tried once: picked, skipped or failed, it is excluded from later selection.
    A refused command ends the harvest where the arm stopped.
    """
    robot = guarded_robot(robot, config.scara, config.control.dt)
    results: list[PickResult] = []
    tried: set[int] = set()
    home = np.asarray(config.home, dtype=np.float64)
    for _ in range(max_picks):
        berry = select_target(perception.snapshot(), config, exclude=tried)
        if berry is None or berry.track_id is None:
            break
        tried.add(berry.track_id)
        results.append(pick(robot, perception, berry.track_id, config))
        if results[-1].outcome == "refused":
            break
        go_home(robot, config, home)
    return results


def go_home(robot: Robot, config: PickingConfig, home: np.ndarray) -> None:
    """Straight down to the home pose's height (never sideways through the plants), then to
    the home joints."""
    scara, c = config.scara, config.control
    q = np.asarray(robot.arm.joints().q, dtype=np.float64)
    tip = forward(scara, q)
    goals = [home]
    if tip[2] > home[2]:
        goals.insert(0, inverse(scara, np.array([tip[0], tip[1], home[2]]), near=q))
    for goal in goals:
        robot.arm.move_joints(goal, c.speed_scale)
        t0 = robot.clock.now()
        while robot.arm.is_moving() and robot.clock.now() - t0 < c.move_timeout:
            robot.clock.sleep(c.dt)
