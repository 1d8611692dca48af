"""The drag direction (Eq. 3), the drag magnitude (Eq. 5) and the drag vector (Eq. 6).

Angles are measured in the arm frame's horizontal plane seen from above (z up): a positive
angle is a counter-clockwise rotation about +z, ``atan2(dy, dx)``. Offsets are obstacle centres
minus the target's centre O, (N, 2) metres.
"""

from __future__ import annotations

import numpy as np

from strawpick.geometry import rotate_2d
from strawpick.runtime.planning.plan import DragDirection

#: Offsets shorter than this (metres) have no direction: an obstacle at the target's centre.
CENTRE_EPS = 1e-6


def obstacle_angles(offsets_xy: np.ndarray) -> np.ndarray:
    """(N,) angle of each (N, 2) offset in [0, 2 pi), counter-clockwise from +x."""
    offsets_xy = np.asarray(offsets_xy, dtype=np.float64).reshape(-1, 2)
    return np.mod(np.arctan2(offsets_xy[:, 1], offsets_xy[:, 0]), 2 * np.pi)


def angular_gaps(angles: np.ndarray) -> np.ndarray:
    """(N,) the counter-clockwise gap from each sorted angle to the next (wrapping), radians.

    ``angles`` must be sorted ascending in [0, 2 pi). One angle gives one gap of 2 pi; equal
    angles give a gap of 0 between them. The gaps sum to 2 pi.
    """
    angles = np.asarray(angles, dtype=np.float64)
    if len(angles) == 1:
        return np.array([2 * np.pi])
    nxt = np.roll(angles, -1)
    nxt[-1] += 2 * np.pi
    return nxt - angles


def drag_direction(offsets_xy: np.ndarray, fallback_xy: np.ndarray) -> DragDirection:
    """Eq. 3: D_drag_N, the unit vector into the largest angular gap between obstacles.

    The obstacles are sorted by angle around O; the gap between neighbours is measured
    counter-clockwise; theta_max is the largest. B_L is the obstacle at the gap's clockwise end,
    and D_drag_N is OB_L / |OB_L| rotated counter-clockwise by theta_max / 2, i.e. the gap's
    bisector.

    Edge cases:
    - one obstacle: the gap is 2 pi and D_drag_N points straight away from it.
    - two obstacles at the same angle: the gap between them is 0, so they act as one and give
      the same direction; B_L is the farther one (sorting is by angle, then distance, and B_L
      ends the tied run).
    - several equal largest gaps: the first in counter-clockwise order from +x wins (B_L with the
      smallest angle in [0, 2 pi)), so the result is deterministic.
    - an obstacle at the target's centre (|OB| < 1e-6 m) has no direction and is left out of the
      angles; when every obstacle is there (or none is given), D_drag_N is ``fallback_xy``
      normalised, theta_max is 2 pi and b_l is None.
    """
    offsets_xy = np.asarray(offsets_xy, dtype=np.float64).reshape(-1, 2)
    dist = np.hypot(offsets_xy[:, 0], offsets_xy[:, 1])
    usable = np.flatnonzero(dist >= CENTRE_EPS)
    if len(usable) == 0:
        fb = np.asarray(fallback_xy, dtype=np.float64)
        norm = float(np.hypot(*fb))
        unit = fb / norm if norm > CENTRE_EPS else np.array([1.0, 0.0])
        return DragDirection(unit=unit, theta_max=2 * np.pi, b_l=None)
    angles = obstacle_angles(offsets_xy[usable])
    order = np.lexsort((dist[usable], angles))
    gaps = angular_gaps(angles[order])
    best = int(np.flatnonzero(gaps >= gaps.max() - 1e-12)[0])
    b_l = int(usable[order[best]])
    theta_max = float(gaps[best])
    unit = rotate_2d(offsets_xy[b_l] / dist[b_l], theta_max / 2)
    return DragDirection(unit=unit / np.hypot(*unit), theta_max=theta_max, b_l=b_l)


def ray_circle_intersections(
    direction: np.ndarray, centers_xy: np.ndarray, radius: float | np.ndarray
) -> np.ndarray:
    """Distances t >= 0 along the ray O + t * direction where it crosses each circle.

    direction: (2,) unit vector from O. centers_xy: (N, 2) circle centres relative to O.
    radius: one radius, or (N,) one per circle.
    Returns the sorted distances of every crossing (the E_i of Fig. 9(b)); a circle the ray
    misses or only touches behind O contributes none, a circle containing O exactly one (its
    exit), a circle ahead of O two (or one where the ray is tangent).
    """
    u = np.asarray(direction, dtype=np.float64)
    c = np.asarray(centers_xy, dtype=np.float64).reshape(-1, 2)
    proj = c @ u  # (N,) u . c
    disc = proj**2 - np.sum(c**2, axis=1) + np.asarray(radius, dtype=np.float64) ** 2
    hits: list[float] = []
    for p, d in zip(proj, disc, strict=True):
        if d < 0:
            continue
        root = float(np.sqrt(d))
        hits.extend(t for t in {p - root, p + root} if t >= 0)
    return np.sort(np.array(hits, dtype=np.float64))


def drag_magnitude(intersections: np.ndarray, cap: float) -> float:
    """Eq. 5: m_drag = |OE_max| when it is at most ``cap`` (k r_gri), else ``cap``.

    With no intersection (the ray meets no risk circle: the obstacles need no drag) the
    magnitude is 0.
    """
    intersections = np.asarray(intersections, dtype=np.float64)
    if intersections.size == 0:
        return 0.0
    return float(min(intersections.max(), cap))


def drag_vector(
    offsets_xy: np.ndarray, r_risk: float | np.ndarray, cap: float, fallback_xy: np.ndarray
) -> tuple[np.ndarray, DragDirection, np.ndarray]:
    """Eq. 3, 5 and 6 together: (D_drag (2,), DragDirection, intersections (M,)).

    The obstacles given both set the direction and, with their risk circles of radius
    ``r_risk`` (one, or (N,) one per obstacle), the magnitude; the drag ray is unbounded, so an
    intersection beyond the layer's circle still counts (and is then capped, since k r_gri
    never exceeds the layer radius).
    """
    direction = drag_direction(offsets_xy, fallback_xy)
    hits = ray_circle_intersections(direction.unit, offsets_xy, r_risk)
    return drag_magnitude(hits, cap) * direction.unit, direction, hits
