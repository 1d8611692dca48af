"""The drag-push rounds of stages 2 and 3 (Fig. 6(c)-(h)) and a whole plan from one look.

A round for one group of obstacles: A on the target's centre line at the group's lowest bottom
(never below the gripper's tip), B = A + D_drag (Eq. 6), C = B raised to end_z (Eq. 2), D back
on the centre line at end_z. Stage 2 groups the central layer's obstacles by Eq. 1 and plans one
round per group that is not isolated (a member inside the risk circle) with the cap r_gri;
stage 3 treats the top layer's obstacles as one group with the cap 2 r_gri, its A at least at
the target's top (the target is enclosed), unless the group starts lower.

Only obstacles whose bottom lies above ``z_done`` (the end_z of the round just finished; the
paper's "obstacles above the gripper tip") are planned, so a look-and-move controller moves on
to the next group; the whole-scene plan chains the rounds the same way.

C and D are at least step_z / 2 above A. On the paper's geometry Eq. 2 always gives that (A is
the group's lowest bottom, end_z at least gro_high_z + step_z / 2 or just under the next
group, 10 mm or more higher); it matters when the tip is already above the group's bottom
(the obstacles sank, or the gripper rose while waiting for the berry), where Eq. 2 alone would
put C at A's height and the drag would lift nothing past the obstacles.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from strawpick.runtime.picking_config import GripperConfig, PlannerConfig
from strawpick.runtime.planning.drag import drag_vector
from strawpick.runtime.planning.groups import end_height, group_by_height
from strawpick.runtime.planning.layers import (
    horizontal_offsets,
    is_isolated,
    isolation_by_layer,
    layer_geometry,
    layer_members,
    risk_radii,
)
from strawpick.runtime.planning.plan import DragPush, LayerGeometry, ScenePlan
from strawpick.runtime.planning.push import fallback_direction, plan_stage1
from strawpick.types import Box3D


def drag_push_round(
    target: Box3D,
    obstacles: Sequence[Box3D],
    group: Sequence[int],
    layer: str,
    start_z: float,
    end_z: float,
    geom: LayerGeometry,
    k: float,
) -> DragPush:
    """A, B, C, D for the obstacles ``group`` (indices into ``obstacles``) around ``target``.

    start_z is A's height, end_z that of C and D (raised to start_z if lower); the drag uses
    Eq. 3, 5, 6 on the group's offsets with their risk circles (:func:`risk_radii`) and the
    cap k r_gri.
    """
    offsets = horizontal_offsets(target, obstacles)[list(group)]
    radii = risk_radii(obstacles, geom)[list(group)]
    drag, direction, hits = drag_vector(offsets, radii, k * geom.r_gri, fallback_direction(target))
    end_z = max(end_z, start_z)
    ox, oy = (float(v) for v in target.center[:2])
    a = np.array([ox, oy, start_z])
    b = a + np.array([drag[0], drag[1], 0.0])
    c = np.array([b[0], b[1], end_z])
    d = np.array([ox, oy, end_z])
    return DragPush(layer, tuple(group), a, b, c, d, drag, direction.theta_max, tuple(hits))


def _low_z(obstacles: Sequence[Box3D], idx: Sequence[int]) -> np.ndarray:
    return np.array([obstacles[i].bottom_z for i in idx], dtype=np.float64)


def plan_central_rounds(
    target: Box3D,
    obstacles: Sequence[Box3D],
    gripper: GripperConfig,
    planner: PlannerConfig,
    tip_z: float,
    z_done: float = -np.inf,
) -> list[DragPush]:
    """Stage 2: a round for each non-isolated central group above ``z_done``, bottom to top,
    chained (each A starts at the previous D's height; the first at ``tip_z``)."""
    geom = layer_geometry(target, gripper, planner)
    central = [i for i in layer_members(target, obstacles, geom)["central"]]
    central = [i for i in central if obstacles[i].bottom_z > z_done]
    low = _low_z(obstacles, central)
    groups = [tuple(central[j] for j in g) for g in group_by_height(low, planner.group_threshold)]
    offsets = horizontal_offsets(target, obstacles)
    radii = risk_radii(obstacles, geom)
    rounds: list[DragPush] = []
    z = tip_z
    for n, group in enumerate(groups):
        upper = _low_z(obstacles, groups[n + 1]) if n + 1 < len(groups) else None
        if is_isolated(offsets[list(group)], radii[list(group)]):
            continue
        end_z = end_height(_low_z(obstacles, group), upper, planner.step_z, planner.offset_push)
        start_z = max(z, float(_low_z(obstacles, group).min()))
        end_z = max(end_z, start_z + planner.step_z / 2)  # see the module docstring
        rnd = drag_push_round(
            target, obstacles, group, "central", start_z, end_z, geom, planner.k_central
        )
        rounds.append(rnd)
        z = rnd.end_z
    return rounds


def plan_top_round(
    target: Box3D,
    obstacles: Sequence[Box3D],
    gripper: GripperConfig,
    planner: PlannerConfig,
    tip_z: float,
    z_done: float = -np.inf,
) -> DragPush | None:
    """Stage 3: one round for the top layer's obstacles above ``z_done``, or None when the
    target is isolated there. A's height: max(tip_z, min(group bottom, target top))."""
    geom = layer_geometry(target, gripper, planner)
    top = [i for i in layer_members(target, obstacles, geom)["top"]]
    top = [i for i in top if obstacles[i].bottom_z > z_done]
    offsets, radii = horizontal_offsets(target, obstacles), risk_radii(obstacles, geom)
    if not top or is_isolated(offsets[top], radii[top]):
        return None
    low = _low_z(obstacles, top)
    order = [top[j] for j in np.argsort(low, kind="stable")]
    start_z = max(tip_z, min(float(low.min()), target.top_z))
    end_z = max(
        end_height(low, None, planner.step_z, planner.offset_push), start_z + planner.step_z / 2
    )
    return drag_push_round(target, obstacles, order, "top", start_z, end_z, geom, planner.k_top)


def plan_scene(
    target: Box3D, obstacles: Sequence[Box3D], gripper: GripperConfig, planner: PlannerConfig
) -> ScenePlan:
    """Every stage planned from this one look (the first look of each stage; the CLI's plan).

    Stage 2 starts at P1's height; stage 3 at the higher of the last stage-2 end_z and the
    target's top (stage 2 ends by rising through the central layer).
    """
    geom = layer_geometry(target, gripper, planner)
    stage1 = plan_stage1(target, obstacles, gripper, planner)
    stage2 = plan_central_rounds(target, obstacles, gripper, planner, float(stage1.P1[2]))
    tip = max([target.top_z] + [r.end_z for r in stage2])
    top = plan_top_round(target, obstacles, gripper, planner, tip)
    return ScenePlan(
        stage1=stage1,
        stage2=tuple(stage2),
        stage3=() if top is None else (top,),
        layers=layer_members(target, obstacles, geom),
        isolated=isolation_by_layer(target, obstacles, geom),
    )
