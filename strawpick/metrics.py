"""Numpy-only evaluation metrics, shared by training, export and evaluation.

Detection: AP@0.5 per class (the paper's metric) and the confusion matrix. AP@0.5 is the area
under the precision-recall curve with *all-point* interpolation (VOC 2010+, and darknet's
``detector map`` default): precision is made monotonically non-increasing from the right and
summed over every recall step. A detection is a true positive when its IoU with a
not-yet-matched ground-truth box of its class in the same image is >= 0.5 (detections are taken
in descending score over the whole set; each one matches its highest-IoU box). Boxes are xyxy
pixels of the original images; ground truth is one :class:`GroundTruth` per image, detections
one :class:`strawpick.types.Detections` per image.

Operating points: the recall and precision of one class's detections scoring over a threshold
(:func:`operating_point`, "over" as the runtime's ``score > threshold``), and the highest
threshold, on a grid of ``step``, whose recall reaches a target (:func:`threshold_for_recall`):
and the threshold of the highest recall at a precision floor (:func:`threshold_for_precision`):
how the runtime's per-class thresholds are read off a held-out PR curve. A curve evaluated down
to a score threshold (``EVAL_CONFIDENCE``) holds every operating point above it: greedy
per-class NMS keeps the same boxes over any threshold whether the threshold is applied before
or after it.

Re-identification: CMC rank-k and mean average precision (mAP). Queries are searched in a
gallery by cosine distance between unit features; a query whose identity is absent from the
gallery is skipped (it has no correct answer to rank).

The torch-side pieces (pycocotools' mAP@0.5:0.95, the PR plot) are in
:mod:`strawpick.train.metrics`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from strawpick.constants import AP_IOU
from strawpick.geometry import iou_matrix_xyxy
from strawpick.types import Detections


@dataclass(frozen=True)
class GroundTruth:
    """The labelled boxes of one image: (N, 4) xyxy pixels and (N,) classes."""

    boxes_xyxy: np.ndarray
    classes: np.ndarray
    width: int
    height: int


@dataclass(frozen=True)
class ClassCurve:
    """The precision-recall curve of one class: recall, precision, score (K,) by score."""

    recall: np.ndarray
    precision: np.ndarray
    scores: np.ndarray
    ap: float
    n_truth: int


def all_point_ap(recall: np.ndarray, precision: np.ndarray) -> float:
    """VOC all-point interpolated AP of a PR curve given in descending-score order."""
    r = np.concatenate([[0.0], recall, [1.0]])
    p = np.concatenate([[0.0], precision, [0.0]])
    p = np.maximum.accumulate(p[::-1])[::-1]
    steps = np.nonzero(r[1:] != r[:-1])[0]
    return float(np.sum((r[steps + 1] - r[steps]) * p[steps + 1]))


def class_curve(
    dets: Sequence[Detections], truths: Sequence[GroundTruth], cls: int, iou_thr: float = AP_IOU
) -> ClassCurve:
    """Greedy matching of class ``cls`` over all images -> its PR curve and AP."""
    n_truth = int(sum(int((t.classes == cls).sum()) for t in truths))
    records: list[tuple[float, int, int]] = []  # (score, image, det index)
    for k, d in enumerate(dets):
        for i in np.nonzero(d.classes == cls)[0].tolist():
            records.append((float(d.scores[i]), k, int(i)))
    records.sort(key=lambda r: -r[0])
    taken = [np.zeros(int((t.classes == cls).sum()), bool) for t in truths]
    tp = np.zeros(len(records))
    for n, (_, k, i) in enumerate(records):
        gt = truths[k].boxes_xyxy[truths[k].classes == cls]
        if len(gt) == 0:
            continue
        ious = iou_matrix_xyxy(dets[k].boxes_xyxy[i : i + 1], gt)[0]
        best = int(np.argmax(ious))
        if ious[best] >= iou_thr and not taken[k][best]:
            taken[k][best] = True
            tp[n] = 1
    ctp, cfp = np.cumsum(tp), np.cumsum(1 - tp)
    recall = ctp / max(n_truth, 1)
    precision = ctp / np.maximum(ctp + cfp, 1e-12)
    ap = all_point_ap(recall, precision) if n_truth else float("nan")
    scores = np.array([r[0] for r in records])
    return ClassCurve(recall, precision, scores, ap, n_truth)


@dataclass(frozen=True)
class OperatingPoint:
    """One class's detections scoring over ``threshold``: how many (``detections``), how many
    of them match a labelled box (``true_positives``), recall (of ``n_truth`` boxes) and
    precision (nan with no detection)."""

    threshold: float
    recall: float
    precision: float
    detections: int
    true_positives: int
    n_truth: int

    def as_dict(self) -> dict[str, float | int]:
        return {
            "threshold": self.threshold,
            "recall": self.recall,
            "precision": self.precision,
            "detections": self.detections,
            "true_positives": self.true_positives,
            "n_truth": self.n_truth,
        }


def operating_point(curve: ClassCurve, threshold: float) -> OperatingPoint:
    """The detections of ``curve`` whose score is over ``threshold`` (strictly, as the
    runtime keeps them)."""
    kept = int(np.count_nonzero(curve.scores > threshold))
    tp = int(round(float(curve.recall[kept - 1]) * curve.n_truth)) if kept else 0
    recall = tp / curve.n_truth if curve.n_truth else float("nan")
    precision = tp / kept if kept else float("nan")
    return OperatingPoint(float(threshold), recall, precision, kept, tp, curve.n_truth)


def threshold_for_recall(
    curve: ClassCurve, target: float, step: float = 0.01
) -> OperatingPoint | None:
    """The operating point at the highest threshold on the grid ``k * step`` (k >= 0) whose
    recall is at least ``target``; None when no threshold reaches it (the curve's last recall
    is below ``target``, or the class has no labelled box)."""
    if not 0.0 <= target <= 1.0 or not step > 0.0:
        raise ValueError(f"threshold_for_recall: target {target} not in [0, 1] or step {step}")
    if curve.n_truth == 0 or len(curve.recall) == 0:
        return None
    reached = np.nonzero(curve.recall >= target - 1e-12)[0]
    if len(reached) == 0:
        return None
    score = float(curve.scores[reached[0]])  # the first detection that reaches the target
    k = int(np.floor(score / step + 1e-9))
    if k * step >= score:  # strictly under the score, so that the detection is kept
        k -= 1
    threshold = round(max(k, 0) * step, 10)
    return operating_point(curve, threshold)


def threshold_for_precision(
    curve: ClassCurve, floor: float, step: float = 0.01
) -> OperatingPoint | None:
    """The operating point of the highest recall whose precision is at least ``floor``, on the
    grid of thresholds ``k * step`` below 1: recall only grows as the threshold falls, so it is
    the lowest such threshold. None when no threshold keeps a detection at that precision."""
    if not 0.0 <= floor <= 1.0 or not step > 0.0:
        raise ValueError(f"threshold_for_precision: floor {floor} not in [0, 1] or step {step}")
    best: OperatingPoint | None = None
    for k in range(int(np.ceil(1.0 / step - 1e-9)) - 1, -1, -1):  # high to low thresholds
        point = operating_point(curve, round(k * step, 10))
        good = point.detections > 0 and point.precision >= floor - 1e-12
        if good and (best is None or point.recall >= best.recall):
            best = point
    return best


def confusion_matrix(
    dets: Sequence[Detections],
    truths: Sequence[GroundTruth],
    n_classes: int,
    conf: float,
    iou_thr: float = AP_IOU,
) -> np.ndarray:
    """(C + 1, C + 1) counts: row = true class, column = predicted class, index C = none.

    Detections with score >= ``conf`` are matched to truths of any class by IoU >= ``iou_thr``,
    highest IoU first, one to one; unmatched truths count as (class, none), unmatched
    detections as (none, class). The ripe/unripe confusion is the 2 x 2 top-left block.
    """
    m = np.zeros((n_classes + 1, n_classes + 1), np.int64)
    for d, t in zip(dets, truths, strict=True):
        keep = d.scores >= conf
        boxes, classes = d.boxes_xyxy[keep], d.classes[keep]
        ious = iou_matrix_xyxy(t.boxes_xyxy, boxes)
        used_t, used_d = set(), set()
        for flat in np.argsort(-ious, axis=None):
            ti, di = np.unravel_index(flat, ious.shape)
            if ious[ti, di] < iou_thr:
                break
            if ti in used_t or di in used_d:
                continue
            used_t.add(ti)
            used_d.add(di)
            m[t.classes[ti], classes[di]] += 1
        for ti in set(range(len(t.classes))) - used_t:
            m[t.classes[ti], n_classes] += 1
        for di in set(range(len(classes))) - used_d:
            m[n_classes, classes[di]] += 1
    return m


def cmc_map(
    query_features: np.ndarray,
    query_ids: Sequence[str] | np.ndarray,
    gallery_features: np.ndarray,
    gallery_ids: Sequence[str] | np.ndarray,
    ranks: Sequence[int] = (1, 5),
) -> dict[str, float]:
    """(Q, D) and (G, D) unit features with their identities -> ``rank1``, ``rank5``, ...,
    ``mAP`` and ``queries`` (how many queries were scored)."""
    q_ids = np.asarray(query_ids)
    g_ids = np.asarray(gallery_ids)
    if len(query_features) != len(q_ids) or len(gallery_features) != len(g_ids):
        raise ValueError("cmc_map: features and identities differ in length")
    distance = 1.0 - np.asarray(query_features) @ np.asarray(gallery_features).T  # (Q, G)
    order = np.argsort(distance, axis=1, kind="stable")
    hits = g_ids[order] == q_ids[:, None]  # (Q, G), gallery sorted nearest first
    valid = hits.any(axis=1)
    hits = hits[valid]
    out = {"queries": float(len(hits))}
    if len(hits) == 0:
        out.update({f"rank{k}": float("nan") for k in ranks} | {"mAP": float("nan")})
        return out
    first = np.argmax(hits, axis=1)  # 0-based rank of the first correct match
    for k in ranks:
        out[f"rank{k}"] = float(np.mean(first < k))
    cum = np.cumsum(hits, axis=1)
    precision = cum / np.arange(1, hits.shape[1] + 1)
    ap = (precision * hits).sum(axis=1) / hits.sum(axis=1)
    out["mAP"] = float(np.mean(ap))
    return out
