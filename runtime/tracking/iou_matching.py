"""IoU cost between tracks and detections: the fallback association of Deep SORT."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from strawpick.geometry import iou_matrix_xyxy, xyah_to_xyxy
from strawpick.runtime.tracking.linear_assignment import INFTY_COST

if TYPE_CHECKING:
    from strawpick.runtime.tracking.track import Track


def iou_cost(
    tracks: Sequence[Track],
    boxes_xyxy: np.ndarray,
    track_indices: Sequence[int],
    detection_indices: Sequence[int],
) -> np.ndarray:
    """(len(track_indices), len(detection_indices)) cost ``1 - IoU``.

    boxes_xyxy: (N, 4) float, pixels, the frame's (valid) detections. A track that has missed
    more than the previous frame gets :data:`INFTY_COST` on its whole row, as in deep_sort: IoU
    association is only for tentative tracks and tracks that missed just one frame.
    """
    cost = np.full((len(track_indices), len(detection_indices)), INFTY_COST)
    if cost.size == 0:
        return cost
    rows = [r for r, k in enumerate(track_indices) if tracks[k].time_since_update <= 1]
    if not rows:
        return cost
    track_boxes = np.stack([tracks[track_indices[r]].to_xyxy() for r in rows])
    iou = iou_matrix_xyxy(track_boxes, boxes_xyxy[np.asarray(detection_indices, dtype=np.intp)])
    cost[rows] = 1.0 - iou
    return cost


def last_observation_iou_cost(
    tracks: Sequence[Track],
    boxes_xyxy: np.ndarray,
    track_indices: Sequence[int],
    detection_indices: Sequence[int],
) -> np.ndarray:
    """(len(track_indices), len(detection_indices)) cost ``1 - IoU`` between each track's last
    observed box (not its prediction) and the detections.

    OC-SORT's observation-centric recovery: a berry that reappears from behind the gripper is
    usually close to where it was last seen, wherever the constant-velocity prediction went.
    """
    cost = np.full((len(track_indices), len(detection_indices)), INFTY_COST)
    if cost.size == 0:
        return cost
    last = np.stack([tracks[k].last_observation for k in track_indices])
    iou = iou_matrix_xyxy(
        xyah_to_xyxy(last), boxes_xyxy[np.asarray(detection_indices, dtype=np.intp)]
    )
    return 1.0 - iou
