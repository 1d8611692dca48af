"""RoI layers around the target, the risk circle, and which obstacles lie in which layer.

Paper Section 2.3.1 (Fig. 5) and the first step of Section 2.3.5 (Fig. 9): three cylinders
share the target's vertical axis, bottom (height h_bot under the target's box, radius 2 r_gri),
central (the box's height, radius 2 r_gri) and top (height h_top above it, radius 3 r_gri). A
target is *not isolated* in a layer when an obstacle of that layer is closer to it than the
risk circle r_risk = r_gri + delta.

Choices the paper leaves open (documented in docs/planner.md):

- An obstacle belongs to exactly one layer, the one containing its box centre's height, and
  only if its centre's horizontal distance to the target's axis is below that layer's radius.
  The central range is closed, [bottom_z, top_z]; bottom is [bottom_z - h_bot, bottom_z) and
  top (top_z, top_z + h_top].
- dis_ob_tar is the horizontal distance between the box centres (the paper's top view), and
  "shorter than r_risk" is strict.
- With ``obstacle_extent`` (hybrid_plus by default) both tests subtract the obstacle's
  horizontal radius (half its box length): the risk radius of obstacle i becomes
  r_risk + radius_i (:func:`risk_radii`), and it lies in a layer when its body reaches into the
  cylinder.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from strawpick.runtime.picking_config import GripperConfig, PlannerConfig
from strawpick.runtime.planning.plan import LAYER_NAMES, LayerGeometry
from strawpick.types import Box3D


def layer_geometry(target: Box3D, gripper: GripperConfig, planner: PlannerConfig) -> LayerGeometry:
    """The radii and z ranges of the three layers around ``target``."""
    return LayerGeometry.around(target.bottom_z, target.top_z, gripper, planner)


def horizontal_offsets(target: Box3D, obstacles: Sequence[Box3D]) -> np.ndarray:
    """(N, 2) obstacle centre minus target centre in the arm frame's xy plane, metres."""
    if not obstacles:
        return np.zeros((0, 2))
    centers = np.stack([b.center[:2] for b in obstacles])
    return centers - target.center[:2]


def extent(box: Box3D, geom: LayerGeometry) -> float:
    """The horizontal radius an obstacle counts with: half its box length, or 0 (centroids)."""
    return float(max(box.size[0], box.size[1]) / 2) if geom.obstacle_extent else 0.0


def risk_radii(obstacles: Sequence[Box3D], geom: LayerGeometry) -> np.ndarray:
    """(N,) the risk circle radius around each obstacle: r_risk (+ its extent)."""
    return np.array([geom.r_risk + extent(b, geom) for b in obstacles], dtype=np.float64)


def layer_of(target: Box3D, obstacle: Box3D, geom: LayerGeometry) -> str | None:
    """The layer ("bottom", "central", "top") that ``obstacle`` lies in, or None (outside)."""
    z = float(obstacle.center[2])
    d = float(np.hypot(*(obstacle.center[:2] - target.center[:2]))) - extent(obstacle, geom)
    lo_b, hi_b = geom.z_range["bottom"]
    lo_c, hi_c = geom.z_range["central"]
    lo_t, hi_t = geom.z_range["top"]
    if lo_c <= z <= hi_c:
        name = "central"
    elif lo_b <= z < hi_b:
        name = "bottom"
    elif lo_t < z <= hi_t:
        name = "top"
    else:
        return None
    return name if d < geom.radius[name] else None


def layer_members(
    target: Box3D, obstacles: Sequence[Box3D], geom: LayerGeometry
) -> dict[str, tuple[int, ...]]:
    """For each layer name, the indices of ``obstacles`` inside it (in the input order)."""
    members: dict[str, list[int]] = {name: [] for name in LAYER_NAMES}
    for i, box in enumerate(obstacles):
        name = layer_of(target, box, geom)
        if name is not None:
            members[name].append(i)
    return {name: tuple(idx) for name, idx in members.items()}


def within_risk(offsets_xy: np.ndarray, r_risk: float | np.ndarray) -> np.ndarray:
    """(N,) bool: dis_ob_tar < r_risk for each (N, 2) horizontal offset (r_risk: one radius or
    (N,), one per obstacle)."""
    offsets_xy = np.asarray(offsets_xy, dtype=np.float64).reshape(-1, 2)
    return np.hypot(offsets_xy[:, 0], offsets_xy[:, 1]) < r_risk


def is_isolated(offsets_xy: np.ndarray, r_risk: float | np.ndarray) -> bool:
    """True when no obstacle (given by its (N, 2) offset) lies inside the risk circle."""
    return not bool(np.any(within_risk(offsets_xy, r_risk)))


def isolation_by_layer(
    target: Box3D, obstacles: Sequence[Box3D], geom: LayerGeometry
) -> dict[str, bool]:
    """For each layer, whether the target is isolated in it (no layer obstacle within r_risk)."""
    members = layer_members(target, obstacles, geom)
    offsets = horizontal_offsets(target, obstacles)
    radii = risk_radii(obstacles, geom)
    return {
        name: is_isolated(offsets[list(idx)], radii[list(idx)]) if idx else True
        for name, idx in members.items()
    }


def fully_isolated(target: Box3D, obstacles: Sequence[Box3D], geom: LayerGeometry) -> bool:
    """No obstacle inside any layer's cylinder at all.

    The wide finger opening is used only then: it is the paper's "no obstacles in all layers",
    read strictly (an obstacle inside a layer but outside the risk circle could still be caught
    by the wider ring).
    """
    return not any(layer_members(target, obstacles, geom).values())
