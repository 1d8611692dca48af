"""The previous method's paths (Xiong et al., 2020a), planned once for the ``look_once`` baseline.

A zig-zag push is a chain of linear moves that push obstacles side to side: in the bottom layer
horizontally from P0 to P1, in the central layer upwards from P1 to the target's top. The top
layer uses an in-hand drag: with the target enclosed, drag it by D_drag (k = 2) and rise, with
no push back. The paper describes these paths only in words; the amplitudes (r_gri / 2 across,
alternating sides) and the number of moves (``zigzag_segments``) are this project's choice.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from strawpick.geometry import rotate_2d
from strawpick.runtime.picking_config import GripperConfig, PlannerConfig
from strawpick.runtime.planning.drag import drag_direction
from strawpick.runtime.planning.layers import (
    horizontal_offsets,
    is_isolated,
    layer_geometry,
    layer_members,
    risk_radii,
)
from strawpick.runtime.planning.plan import Stage1Plan, point_list
from strawpick.runtime.planning.push import fallback_direction, plan_stage1
from strawpick.runtime.planning.stages import plan_top_round
from strawpick.types import Box3D


@dataclass(frozen=True)
class LookOncePlan:
    """Every waypoint of the look_once baseline, (3,) arm frame, metres, in execution order.

    approach: the stage-1 moves with the fingers closed (ending where they open).
    central: the upward zig-zag (or a straight rise) through the central layer.
    top: the in-hand drag and rise through the top layer.
    """

    stage1: Stage1Plan
    approach: tuple[np.ndarray, ...]
    central: tuple[np.ndarray, ...]
    top: tuple[np.ndarray, ...]

    def to_dict(self) -> dict[str, object]:
        return {
            "stage1": self.stage1.to_dict(),
            "approach": [point_list(p) for p in self.approach],
            "central": [point_list(p) for p in self.central],
            "top": [point_list(p) for p in self.top],
        }


def zigzag_horizontal(
    p0: np.ndarray, p1: np.ndarray, amplitude: float, segments: int
) -> list[np.ndarray]:
    """Points after P0 along P0 -> P1, alternating ``amplitude`` to each side; ends at P1."""
    p0, p1 = np.asarray(p0, np.float64), np.asarray(p1, np.float64)
    axis = (p1 - p0)[:2]
    n = float(np.hypot(*axis))
    side = rotate_2d(axis / n, np.pi / 2) if n > 0 else np.array([0.0, 1.0])
    points = []
    for i in range(1, segments):
        s = 1.0 if i % 2 else -1.0
        p = p0 + (i / segments) * (p1 - p0)
        points.append(p + np.array([*(s * amplitude * side), 0.0]))
    return [*points, p1]


def zigzag_vertical(
    center_xy: np.ndarray,
    z0: float,
    z1: float,
    across: np.ndarray,
    amplitude: float,
    segments: int,
) -> list[np.ndarray]:
    """Points rising from z0 to z1, alternating ``amplitude`` along ``across`` (2,) unit either
    side of the centre line; ends on the centre line at z1."""
    points = []
    for i in range(1, segments):
        s = 1.0 if i % 2 else -1.0
        xy = np.asarray(center_xy, np.float64) + s * amplitude * np.asarray(across, np.float64)
        points.append(np.array([xy[0], xy[1], z0 + (i / segments) * (z1 - z0)]))
    return [*points, np.array([center_xy[0], center_xy[1], z1])]


def plan_look_once(
    target: Box3D, obstacles: Sequence[Box3D], gripper: GripperConfig, planner: PlannerConfig
) -> LookOncePlan:
    """Every layer planned from one look, the way the previous system did."""
    geom = layer_geometry(target, gripper, planner)
    members = layer_members(target, obstacles, geom)
    offsets = horizontal_offsets(target, obstacles)
    s1 = plan_stage1(target, obstacles, gripper, planner)
    amp = gripper.r_gri / 2
    n = planner.zigzag_segments
    approach = [s1.P1] if s1.P0 is None else [s1.P0, *zigzag_horizontal(s1.P0, s1.P1, amp, n)]
    central_idx = list(members["central"])
    z0, z1 = float(s1.P1[2]), target.top_z
    if central_idx and not is_isolated(
        offsets[central_idx], risk_radii(obstacles, geom)[central_idx]
    ):
        toward = -drag_direction(offsets[central_idx], fallback_direction(target)).unit
        central = zigzag_vertical(target.center[:2], z0, z1, toward, amp, n)
    else:
        central = [np.array([target.center[0], target.center[1], z1])]
    top_round = plan_top_round(target, obstacles, gripper, planner, z1)
    top = [] if top_round is None else [top_round.A, top_round.B, top_round.C]
    return LookOncePlan(s1, tuple(approach), tuple(central), tuple(top))
