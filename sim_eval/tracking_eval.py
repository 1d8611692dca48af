"""Tracking evaluation: MOTA, IDF1, ID switches and fragmentations through motmetrics.

Ground truth and hypotheses are per-frame ``(ids (M,), boxes (M, 4) xyxy pixels)``. The
frame-to-frame distances are computed here (``1 - IoU``, no pairing below ``iou_threshold``)
with :func:`strawpick.geometry.iou_matrix_xyxy`: motmetrics 1.4's own ``iou_matrix`` calls
``np.asfarray``, which NumPy 2 removed, so it is never called and NumPy is never patched.

:func:`run_tracker` runs a :class:`~strawpick.runtime.tracking.Tracker` over per-frame
detections and features and returns its hypotheses in the same form.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import motmetrics as mm
import numpy as np

from strawpick.geometry import iou_matrix_xyxy
from strawpick.runtime.tracking.tracker import Tracker, TrackerConfig
from strawpick.types import Detections

#: motmetrics metric names -> the names in strawpick's summaries.
METRICS: dict[str, str] = {
    "mota": "MOTA",
    "motp": "MOTP",
    "idf1": "IDF1",
    "idp": "IDP",
    "idr": "IDR",
    "num_switches": "ID_switches",
    "num_fragmentations": "fragmentations",
    "precision": "precision",
    "recall": "recall",
    "num_false_positives": "false_positives",
    "num_misses": "misses",
    "num_objects": "gt_boxes",
    "num_unique_objects": "gt_ids",
    "mostly_tracked": "mostly_tracked",
    "mostly_lost": "mostly_lost",
}


@dataclass(frozen=True)
class FrameBoxes:
    """The boxes of one frame: frame number (1-based), ids (M,), boxes_xyxy (M, 4) pixels."""

    frame: int
    ids: np.ndarray
    boxes_xyxy: np.ndarray


def iou_distances(gt_xyxy: np.ndarray, hyp_xyxy: np.ndarray, iou_threshold: float) -> np.ndarray:
    """(M, K) motmetrics distances: ``1 - IoU``, NaN (no pairing) where IoU < iou_threshold."""
    iou = iou_matrix_xyxy(gt_xyxy, hyp_xyxy)
    return np.where(iou >= iou_threshold, 1.0 - iou, np.nan)


def accumulate(
    gt: Sequence[FrameBoxes], hyp: Sequence[FrameBoxes], iou_threshold: float = 0.5
) -> mm.MOTAccumulator:
    """Match ground truth and hypotheses frame by frame; frames missing on one side count as
    empty there."""
    acc = mm.MOTAccumulator(auto_id=False)
    gt_by_frame = {f.frame: f for f in gt}
    hyp_by_frame = {f.frame: f for f in hyp}
    empty = FrameBoxes(0, np.zeros(0, np.int64), np.zeros((0, 4)))
    for frame in sorted(set(gt_by_frame) | set(hyp_by_frame)):
        g = gt_by_frame.get(frame, empty)
        h = hyp_by_frame.get(frame, empty)
        acc.update(
            g.ids.tolist(),
            h.ids.tolist(),
            iou_distances(g.boxes_xyxy, h.boxes_xyxy, iou_threshold),
            frameid=frame,
        )
    return acc


def summarize(accumulators: Mapping[str, mm.MOTAccumulator]) -> dict[str, dict[str, float]]:
    """Per sequence and ``OVERALL``: every metric of :data:`METRICS`, as plain floats."""
    names = list(accumulators)
    mh = mm.metrics.create()
    table = mh.compute_many(
        [accumulators[n] for n in names],
        metrics=list(METRICS),
        names=names,
        generate_overall=len(names) > 1,
    )
    out: dict[str, dict[str, float]] = {}
    for row_name, row in table.iterrows():
        out[str(row_name)] = {METRICS[m]: float(row[m]) for m in METRICS}
    if len(names) == 1:
        out["OVERALL"] = dict(out[names[0]])
    return out


def run_tracker(
    frames: Iterable[tuple[Detections, np.ndarray]],
    config: TrackerConfig | None = None,
    max_time_since_update: int = 0,
) -> list[FrameBoxes]:
    """Track a sequence of ``(detections, features (N, D))`` frames -> hypotheses per frame.

    A track is reported in the frames it was matched (and up to ``max_time_since_update``
    frames after, at its predicted box).
    """
    tracker = Tracker(config)
    hyp = []
    for i, (detections, features) in enumerate(frames, start=1):
        tracker.predict()
        tracker.update(detections, features)
        outputs = tracker.outputs(max_time_since_update)
        ids = np.array([o.track_id for o in outputs], dtype=np.int64)
        boxes = np.array([o.box_xyxy for o in outputs], dtype=np.float64).reshape(-1, 4)
        hyp.append(FrameBoxes(i, ids, boxes))
    return hyp
