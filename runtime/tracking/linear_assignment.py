"""Assignment of detections to tracks: min-cost matching, the matching cascade, the gate.

Costs are ``(len(track_indices), len(detection_indices))`` matrices built by a distance
callback ``distance(tracks, track_indices, detection_indices) -> cost``; indices are positions in
the tracker's track list and in the frame's detection arrays. Matching uses
:func:`scipy.optimize.linear_sum_assignment` (the Hungarian method's optimum).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import linear_sum_assignment

if TYPE_CHECKING:
    from strawpick.runtime.tracking.track import Track

#: The cost of a forbidden pairing (gated out, or a stale track in the IoU stage).
INFTY_COST = 1e5

DistanceFn = Callable[[Sequence["Track"], Sequence[int], Sequence[int]], np.ndarray]
Matches = list[tuple[int, int]]


def min_cost_matching(
    distance: DistanceFn,
    max_distance: float,
    tracks: Sequence[Track],
    track_indices: Sequence[int],
    detection_indices: Sequence[int],
) -> tuple[Matches, list[int], list[int]]:
    """Optimal assignment with a cost ceiling -> (matches, unmatched tracks, unmatched dets).

    Pairs whose cost exceeds ``max_distance`` are not matches: both stay unmatched.
    """
    if len(track_indices) == 0 or len(detection_indices) == 0:
        return [], list(track_indices), list(detection_indices)
    cost = np.array(distance(tracks, track_indices, detection_indices), dtype=np.float64)
    cost[cost > max_distance] = max_distance + 1e-5
    rows, cols = linear_sum_assignment(cost)
    admissible = cost[rows, cols] <= max_distance
    rows, cols = rows[admissible].tolist(), cols[admissible].tolist()
    matches: Matches = [
        (track_indices[r], detection_indices[c]) for r, c in zip(rows, cols, strict=True)
    ]
    matched_rows, matched_cols = set(rows), set(cols)
    unmatched_tracks = [k for r, k in enumerate(track_indices) if r not in matched_rows]
    unmatched_dets = [d for c, d in enumerate(detection_indices) if c not in matched_cols]
    return matches, unmatched_tracks, unmatched_dets


def matching_cascade(
    distance: DistanceFn,
    max_distance: float,
    cascade_depth: int,
    tracks: Sequence[Track],
    track_indices: Sequence[int],
    detection_indices: Sequence[int],
) -> tuple[Matches, list[int], list[int]]:
    """Deep SORT's cascade: tracks seen more recently pick their detections first.

    Level ``l`` (0-based) matches the tracks whose ``time_since_update == 1 + l`` against the
    detections that earlier levels left, for ``l < cascade_depth``.
    """
    unmatched_dets = list(detection_indices)
    matches: Matches = []
    by_level: dict[int, list[int]] = {}
    for k in track_indices:
        by_level.setdefault(tracks[k].time_since_update, []).append(k)
    for level in sorted(by_level):  # the non-empty levels 1, 2, ... in order
        if not unmatched_dets or level > cascade_depth:
            break
        level_tracks = by_level[level]
        level_matches, _, unmatched_dets = min_cost_matching(
            distance, max_distance, tracks, level_tracks, unmatched_dets
        )
        matches += level_matches
    matched = {k for k, _ in matches}
    unmatched_tracks = [k for k in track_indices if k not in matched]
    return matches, unmatched_tracks, unmatched_dets


def gate_cost_matrix(
    cost: np.ndarray, gating_distances: np.ndarray, gating_threshold: float
) -> np.ndarray:
    """Forbid (set to :data:`INFTY_COST`) every pairing outside the track's Mahalanobis gate.

    cost, gating_distances: (len(track_indices), len(detection_indices)); the squared
    Mahalanobis distances come from :meth:`KalmanFilter.gating_distance_batch`. ``cost`` is
    changed in place and returned.
    """
    cost[gating_distances > gating_threshold] = INFTY_COST
    return cost
