"""Detection metrics: AP@0.5 per class (the paper's metric), COCO mAP@0.5:0.95, confusion, PR.

AP@0.5 is the area under the precision-recall curve with *all-point* interpolation (VOC 2010+,
and darknet's ``detector map`` default): precision is made monotonically non-increasing from the
right and summed over every recall step. A detection is a true positive when its IoU with a
not-yet-matched ground-truth box of its class in the same image is >= 0.5 (detections are taken
in descending score over the whole set; each one matches its highest-IoU box). mAP@0.5:0.95 is
pycocotools' ``stats[0]`` on the same boxes.

Boxes are xyxy pixels of the original images; ground truth is a
:class:`strawpick.datasets.types.Sample` list, detections one
:class:`strawpick.types.Detections` per sample.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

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
    dets: Sequence[Detections], truths: Sequence[GroundTruth], cls: int, iou_thr: float = 0.5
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


def coco_map(
    dets: Sequence[Detections], truths: Sequence[GroundTruth], n_classes: int
) -> tuple[float, float]:
    """pycocotools' (mAP@0.5:0.95, mAP@0.5) over all classes; nan without any box."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    images: list[dict] = []
    anns: list[dict] = []
    results: list[dict] = []
    for k, (d, t) in enumerate(zip(dets, truths, strict=True)):
        images.append({"id": k, "width": t.width, "height": t.height})
        for b, c in zip(t.boxes_xyxy, t.classes, strict=True):
            w, h = float(b[2] - b[0]), float(b[3] - b[1])
            anns.append(
                {
                    "id": len(anns) + 1,
                    "image_id": k,
                    "category_id": int(c),
                    "bbox": [float(b[0]), float(b[1]), w, h],
                    "area": w * h,
                    "iscrowd": 0,
                }
            )
        for b, s, c in zip(d.boxes_xyxy, d.scores, d.classes, strict=True):
            box = [float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])]
            results.append({"image_id": k, "category_id": int(c), "bbox": box, "score": float(s)})
    if not anns or not results:
        return float("nan") if not anns else 0.0, float("nan") if not anns else 0.0
    gt = COCO()
    gt.dataset = {
        "images": images,
        "annotations": anns,
        "categories": [{"id": c, "name": str(c)} for c in range(n_classes)],
    }
    with contextlib.redirect_stdout(io.StringIO()):
        gt.createIndex()
        dt = gt.loadRes(results)
        ev = COCOeval(gt, dt, "bbox")
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
    return float(ev.stats[0]), float(ev.stats[1])


def confusion_matrix(
    dets: Sequence[Detections],
    truths: Sequence[GroundTruth],
    n_classes: int,
    conf: float,
    iou_thr: float = 0.5,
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


def plot_pr_curves(curves: Sequence[ClassCurve], names: Sequence[str], path: Path) -> Path:
    """Precision-recall curves of every class in one PNG (like the paper's Fig. 11a)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 4.2), dpi=120)
    for curve, name in zip(curves, names, strict=True):
        r = np.concatenate([[0.0], curve.recall])
        p = np.concatenate([[1.0], curve.precision])
        ax.plot(r, p, label=f"{name} (AP {100 * curve.ap:.1f}%)")
    ax.set(xlabel="Recall", ylabel="Precision", xlim=(0, 1), ylim=(0, 1.02))
    ax.set_title("Precision-recall, IoU 0.5")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
