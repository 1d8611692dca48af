"""The planner's value types: layer geometry, the stage-1 push and the drag-push rounds.

All points are (3,) arrays in the arm frame, metres (z up); vectors are (2,) horizontal arm-frame
vectors. Every type has ``to_dict`` for the plan CLI and the pick log (plain JSON data).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strawpick.runtime.picking_config import GripperConfig, PlannerConfig

LAYER_NAMES: tuple[str, ...] = ("bottom", "central", "top")


def point_list(v: np.ndarray | None) -> list[float] | None:
    return None if v is None else [round(float(x), 6) + 0.0 for x in v]


@dataclass(frozen=True)
class LayerGeometry:
    """The RoI around one target (paper Fig. 5, Fig. 9): radii and z ranges, metres.

    r_bot = r_cen = 2 r_gri, r_top = 3 r_gri by default; r_risk = r_gri + delta.
    z ranges (lo, hi): bottom (bottom_z - h_bot, bottom_z), central (bottom_z, top_z),
    top (top_z, top_z + h_top) of the target's box. obstacle_extent: whether obstacles count
    with their horizontal radius (see :class:`PlannerConfig`).
    """

    r_gri: float
    r_risk: float
    radius: dict[str, float]
    z_range: dict[str, tuple[float, float]]
    obstacle_extent: bool = False

    @staticmethod
    def around(
        target_bottom_z: float, target_top_z: float, gripper: GripperConfig, planner: PlannerConfig
    ) -> LayerGeometry:
        r = gripper.r_gri
        return LayerGeometry(
            r_gri=r,
            r_risk=r + planner.delta,
            radius={
                "bottom": planner.bottom_radius_factor * r,
                "central": planner.central_radius_factor * r,
                "top": planner.top_radius_factor * r,
            },
            z_range={
                "bottom": (target_bottom_z - planner.h_bot, target_bottom_z),
                "central": (target_bottom_z, target_top_z),
                "top": (target_top_z, target_top_z + planner.h_top),
            },
            obstacle_extent=bool(planner.obstacle_extent),
        )


@dataclass(frozen=True)
class DragDirection:
    """Eq. 3's result. unit: (2,) D_drag_N. theta_max: the entrance angle [rad].
    b_l: index (into the obstacles given) of B_L, or None when the fallback direction was used."""

    unit: np.ndarray
    theta_max: float
    b_l: int | None


@dataclass(frozen=True)
class Stage1Plan:
    """Stage 1 (Fig. 6(a)-(b)).

    mode: "push" (P0 -> P1 with the fingers closed, then open), "direct" (no bottom obstacle:
    straight to P1,l and open) or "isolated" (no obstacle in any layer: P1,l, wide opening).
    P0: (3,) push start, or None. P1: (3,) where the fingers open (P1,l in direct/isolated mode).
    push: (2,) D_push (Eq. 4) or None. obstacles: indices of the bottom-layer obstacles used.
    """

    mode: str
    P0: np.ndarray | None
    P1: np.ndarray
    push: np.ndarray | None
    obstacles: tuple[int, ...] = ()
    theta_max: float | None = None

    @property
    def open_wide(self) -> bool:
        return self.mode == "isolated"

    def to_dict(self) -> dict[str, object]:
        return {
            "mode": self.mode,
            "P0": point_list(self.P0),
            "P1": point_list(self.P1),
            "push": point_list(self.push),
            "obstacles": list(self.obstacles),
            "theta_max": None if self.theta_max is None else round(self.theta_max, 6),
        }


@dataclass(frozen=True)
class DragPush:
    """One drag-push round (Fig. 6(c)-(f)): A -> B -> C -> D, all (3,) arm frame, metres.

    A: under the target's centre line at the group's lowest bottom. B = A + D_drag (Eq. 6).
    C: B raised to end_z (Eq. 2). D: back on the centre line at end_z (the push back).
    group: indices of the obstacles in this group; drag: (2,) D_drag; intersections: the
    distances |OE_i| along the drag ray (Eq. 5).
    """

    layer: str
    group: tuple[int, ...]
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    drag: np.ndarray
    theta_max: float
    intersections: tuple[float, ...]

    @property
    def end_z(self) -> float:
        return float(self.D[2])

    def points(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        return self.A, self.B, self.C, self.D

    def to_dict(self) -> dict[str, object]:
        return {
            "layer": self.layer,
            "group": list(self.group),
            "A": point_list(self.A),
            "B": point_list(self.B),
            "C": point_list(self.C),
            "D": point_list(self.D),
            "drag": point_list(self.drag),
            "theta_max": round(self.theta_max, 6),
            "intersections": [round(v, 6) for v in self.intersections],
        }


@dataclass(frozen=True)
class ScenePlan:
    """A whole plan from one look at a scene: stage 1, the stage-2 and stage-3 rounds, and
    which obstacles lie in which layer (indices into the scene's obstacle list)."""

    stage1: Stage1Plan
    stage2: tuple[DragPush, ...]
    stage3: tuple[DragPush, ...]
    layers: dict[str, tuple[int, ...]]
    isolated: dict[str, bool]

    def to_dict(self) -> dict[str, object]:
        return {
            "stage1": self.stage1.to_dict(),
            "stage2": [r.to_dict() for r in self.stage2],
            "stage3": [r.to_dict() for r in self.stage3],
            "layers": {k: list(v) for k, v in self.layers.items()},
            "isolated": dict(self.isolated),
        }
