"""Stage 1, the push in the bottom layer: Eq. 4 and the points P0, P1, P1,l (Fig. 6(a)-(b)).

P1 is the centre of the target box's bottom, ``offset_push`` lower. When the target is not
isolated in the bottom layer (an obstacle of that layer inside the risk circle), the gripper
comes from P0 = P1 - D_push with its fingers closed and pushes to P1, where it opens; the push
direction comes from every bottom-layer obstacle (Eq. 3, 4). Otherwise it goes straight to
P1,l, ``low_offset`` (30 mm) below P1, and opens there; wide when the target is isolated in
every layer.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from strawpick.runtime.picking_config import GripperConfig, PlannerConfig
from strawpick.runtime.planning.drag import CENTRE_EPS, drag_direction
from strawpick.runtime.planning.layers import (
    fully_isolated,
    horizontal_offsets,
    is_isolated,
    layer_geometry,
    layer_members,
    risk_radii,
)
from strawpick.runtime.planning.plan import Stage1Plan
from strawpick.types import Box3D


def push_vector(drag_unit: np.ndarray, r_bot: float) -> np.ndarray:
    """Eq. 4: D_push = -r_bot D_drag_N, (2,) metres: the motion P0 -> P1."""
    return -r_bot * np.asarray(drag_unit, dtype=np.float64)


def fallback_direction(target: Box3D) -> np.ndarray:
    """(2,) the direction used when no obstacle gives one (all at the target's centre).

    From the target towards the arm's base axis: the side the arm comes from, where a cluster
    has the least fruit. +x when the target sits on the base axis itself.
    """
    xy = -np.asarray(target.center[:2], dtype=np.float64)
    n = float(np.hypot(*xy))
    return xy / n if n > CENTRE_EPS else np.array([1.0, 0.0])


def push_points(target: Box3D, push: np.ndarray, offset_push: float) -> tuple[np.ndarray, ...]:
    """(P0, P1): P1 the target's bottom centre lowered by ``offset_push``; P0 = P1 - D_push."""
    p1 = target.bottom_center - np.array([0.0, 0.0, offset_push])
    p0 = p1 - np.array([push[0], push[1], 0.0])
    return p0, p1


def low_point(target: Box3D, planner: PlannerConfig) -> np.ndarray:
    """P1,l: ``low_offset`` below P1 (the bottom centre lowered by offset_push)."""
    return target.bottom_center - np.array([0.0, 0.0, planner.offset_push + planner.low_offset])


def plan_stage1(
    target: Box3D,
    obstacles: Sequence[Box3D],
    gripper: GripperConfig,
    planner: PlannerConfig,
) -> Stage1Plan:
    """The stage-1 plan for ``target`` among ``obstacles`` (every other berry, any layer)."""
    geom = layer_geometry(target, gripper, planner)
    members = layer_members(target, obstacles, geom)
    bottom = list(members["bottom"])
    offsets = horizontal_offsets(target, obstacles)[bottom]
    if bottom and not is_isolated(offsets, risk_radii(obstacles, geom)[bottom]):
        direction = drag_direction(offsets, fallback_direction(target))
        push = push_vector(direction.unit, geom.radius["bottom"])
        p0, p1 = push_points(target, push, planner.offset_push)
        return Stage1Plan("push", p0, p1, push, tuple(bottom), direction.theta_max)
    mode = "isolated" if fully_isolated(target, obstacles, geom) else "direct"
    return Stage1Plan(mode, None, low_point(target, planner), None, tuple(bottom))
