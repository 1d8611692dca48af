"""Detection metrics that need more than numpy: pycocotools' mAP@0.5:0.95 and the PR plot.

The numpy metrics (AP@0.5 per class, the confusion matrix, re-ID CMC and mAP) are in
:mod:`strawpick.metrics`, where export and evaluation may import them too. mAP@0.5:0.95 is
pycocotools' ``stats[0]`` on the same boxes as AP@0.5.
"""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from strawpick.metrics import ClassCurve, GroundTruth, OperatingPoint
from strawpick.types import Detections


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


def plot_pr_curves(
    curves: Sequence[ClassCurve],
    names: Sequence[str],
    path: Path,
    points: Sequence[Sequence[tuple[str, OperatingPoint]]] = (),
) -> Path:
    """Precision-recall curves of every class in one PNG (like the paper's Fig. 11a).

    ``points``: per class (in class order), labelled operating points marked on its curve
    (the runtime's threshold, the one reaching a recall target)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 5), dpi=120)
    markers: dict[str, str] = {}  # one marker per label, the same on every class's curve
    for k, (curve, name) in enumerate(zip(curves, names, strict=True)):
        r = np.concatenate([[0.0], curve.recall])
        p = np.concatenate([[1.0], curve.precision])
        (line,) = ax.plot(r, p, label=f"{name} (AP {100 * curve.ap:.1f}%)")
        for label, point in points[k] if k < len(points) else ():
            marker = markers.setdefault(label, "ovsD^<>"[len(markers) % 7])
            if point.detections == 0:
                continue
            ax.plot(
                point.recall,
                point.precision,
                marker,
                color=line.get_color(),
                markeredgecolor="black",
                label=f"{name} {label} @ {point.threshold:g}: "
                f"R {100 * point.recall:.0f}% P {100 * point.precision:.0f}%",
            )
    ax.set(xlabel="Recall", ylabel="Precision", xlim=(0, 1), ylim=(0, 1.02))
    ax.set_title("Precision-recall, IoU 0.5")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower left", fontsize="small")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path
