"""Evaluate a detector on a dataset: the same function runs inside training and behind
``strawpick eval detector``.

Images go through the dataset's own un-augmented geometry (:func:`strawpick.preprocess.preprocess`:
darknet's resize, or letterbox when the cfg says ``letter_box=1``); boxes come back to the
original image pixels through the same geometry.
Detections are darknet's: every box whose ``objectness * class probability`` exceeds
``conf_thresh`` for some class is one detection of that class, then per-class NMS at
``nms_iou``.

Beside AP, each class's operating points are read off its PR curve
(:func:`strawpick.metrics.operating_point`): at the runtime's threshold for that class (the
target's ``confusion_conf``, the obstacles' ``obstacle_conf``, roles from the class names as
:mod:`strawpick.runtime.class_roles` maps them) and at the highest threshold that reaches
``recall_target`` (how the runtime's obstacle threshold is chosen).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn
from torchvision.ops import batched_nms

from strawpick.constants import (
    DETECTION_CONFIDENCE,
    EVAL_CONFIDENCE,
    NMS_IOU,
    OBSTACLE_CONFIDENCE,
    PRECISION_FLOOR,
    RECALL_TARGET,
)
from strawpick.datasets import read_dataset
from strawpick.datasets.torch_dataset import DetectionTorchDataset, collate_fn
from strawpick.datasets.validate import check_classes
from strawpick.metrics import (
    ClassCurve,
    GroundTruth,
    OperatingPoint,
    class_curve,
    confusion_matrix,
    operating_point,
    threshold_for_precision,
    threshold_for_recall,
)
from strawpick.models.checkpoint import DETECTOR_TRAINING, detector_weights, read_checkpoint_of
from strawpick.models.darknet import Darknet
from strawpick.models.weights import load_darknet_weights
from strawpick.models.yolo import YoloHead, decode
from strawpick.preprocess import boxes_network_to_image, letterbox_geometry
from strawpick.runtime.class_roles import ClassRolesError, class_roles
from strawpick.train.detector import build
from strawpick.train.detector.config import EvalConfig
from strawpick.train.metrics import coco_map, plot_pr_curves
from strawpick.types import Detections


@dataclass(frozen=True)
class EvalResult:
    """Metrics of one evaluation; ``ap50`` per class (nan for a class without boxes).
    thresholds: the runtime's score threshold of each class (:func:`runtime_thresholds`;
    empty: none given); recall_target, precision_floor: the recall whose threshold and the
    precision at which the highest recall :meth:`operating_points` reports."""

    class_names: tuple[str, ...]
    ap50: tuple[float, ...]
    map50: float
    map50_95: float
    coco_map50: float
    confusion: np.ndarray  # (C + 1, C + 1), rows true, columns predicted, last = none
    curves: tuple[ClassCurve, ...]
    thresholds: tuple[float, ...] = ()
    recall_target: float = RECALL_TARGET
    precision_floor: float = PRECISION_FLOOR

    def operating_points(self) -> list[dict[str, OperatingPoint | None]]:
        """Per class: ``runtime`` (at its runtime threshold; absent without thresholds),
        ``recall_target`` (the highest threshold reaching the target recall) and
        ``precision_floor`` (the highest recall at that precision); None where none does."""
        out: list[dict[str, OperatingPoint | None]] = []
        for k, curve in enumerate(self.curves):
            points: dict[str, OperatingPoint | None] = {}
            if self.thresholds:
                points["runtime"] = operating_point(curve, self.thresholds[k])
            points["recall_target"] = threshold_for_recall(curve, self.recall_target)
            points["precision_floor"] = threshold_for_precision(curve, self.precision_floor)
            out.append(points)
        return out

    def summary(self) -> dict:
        """Plain numbers for logs, checkpoints and JSON."""
        return {
            "map50": self.map50,
            "map50_95": self.map50_95,
            "coco_map50": self.coco_map50,
            **{f"ap50/{n}": a for n, a in zip(self.class_names, self.ap50, strict=True)},
        }


def runtime_thresholds(
    names: Sequence[str], conf: float = DETECTION_CONFIDENCE, obstacle: float = OBSTACLE_CONFIDENCE
) -> tuple[float, ...]:
    """The runtime's threshold of each class named ``names`` with the default class roles:
    ``obstacle`` for the obstacles, ``conf`` for the target (and for every class of names the
    roles cannot map), as ``strawpick.runtime.detector.class_thresholds`` resolves them."""
    try:
        roles = class_roles(names)
    except ClassRolesError:
        return tuple(float(conf) for _ in names)
    return tuple(float(obstacle if k in roles.obstacles else conf) for k in range(len(names)))


def to_original_pixels(
    boxes_net: np.ndarray, image_wh: tuple[int, int], net_wh: tuple[int, int], letter_box: bool
) -> np.ndarray:
    """(N, 4) xyxy network pixels -> original image pixels (inverse of the eval geometry)."""
    info = letterbox_geometry(image_wh[0], image_wh[1], net_wh[0], net_wh[1], letter_box)
    return boxes_network_to_image(boxes_net, info)


def postprocess(
    raws: list[torch.Tensor],
    heads: Sequence[YoloHead],
    net_wh: tuple[int, int],
    conf_thresh: float,
    nms_iou: float,
) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Raw head outputs of a batch -> per image (boxes xyxy network px, scores, classes)."""
    boxes, obj, cls = decode([r.float() for r in raws], list(heads), *net_wh)
    results = []
    for b in range(boxes.shape[0]):
        scores = obj[b, :, None] * cls[b]  # (N, C)
        idx, c = torch.nonzero(scores > conf_thresh, as_tuple=True)
        bx, sc = boxes[b, idx], scores[idx, c]
        keep = batched_nms(bx, sc, c, nms_iou)
        results.append(
            (bx[keep].cpu().numpy(), sc[keep].cpu().numpy(), c[keep].cpu().numpy().astype(np.int64))
        )
    return results


@torch.no_grad()
def predict(
    model: nn.Module,
    heads: Sequence[YoloHead],
    tds: DetectionTorchDataset,
    device: torch.device,
    conf_thresh: float,
    nms_iou: float,
    batch: int = 8,
) -> list[Detections]:
    """Detections (original image pixels) for every image of an un-augmented dataset."""
    was_training = model.training
    model.eval()
    dets: list[Detections] = []
    net_wh = tds.net_wh
    for start in range(0, len(tds), batch):
        items = [tds[i] for i in range(start, min(start + batch, len(tds)))]
        images, _ = collate_fn(items)
        per_image = postprocess(model(images.to(device)), heads, net_wh, conf_thresh, nms_iou)
        for k, (bx, sc, c) in enumerate(per_image):
            s = tds.ds.samples[start + k]
            orig = to_original_pixels(bx, (s.width, s.height), net_wh, tds.letter_box)
            dets.append(Detections(orig.astype(np.float32), sc.astype(np.float32), c))
    model.train(was_training)
    return dets


def ground_truth(tds: DetectionTorchDataset) -> list[GroundTruth]:
    return [GroundTruth(s.boxes_xyxy, s.classes, s.width, s.height) for s in tds.ds.samples]


def evaluate(
    model: nn.Module,
    heads: Sequence[YoloHead],
    tds: DetectionTorchDataset,
    device: torch.device,
    conf_thresh: float = EVAL_CONFIDENCE,
    nms_iou: float = NMS_IOU,
    confusion_conf: float = DETECTION_CONFIDENCE,
    obstacle_conf: float = OBSTACLE_CONFIDENCE,
    recall_target: float = RECALL_TARGET,
    precision_floor: float = PRECISION_FLOOR,
) -> tuple[EvalResult, list[Detections]]:
    """AP@0.5 per class, mAP@0.5:0.95 (pycocotools), confusion and PR curves on ``tds``, and
    the operating points at the runtime's thresholds (``confusion_conf`` for the target,
    ``obstacle_conf`` for the obstacles), at ``recall_target`` and at ``precision_floor``."""
    dets = predict(model, heads, tds, device, conf_thresh, nms_iou)
    truths = ground_truth(tds)
    names = tds.ds.class_names
    curves = tuple(class_curve(dets, truths, c) for c in range(len(names)))
    ap50 = tuple(c.ap for c in curves)
    valid = [a for a in ap50 if not np.isnan(a)]
    map50 = float(np.mean(valid)) if valid else float("nan")
    map50_95, coco50 = coco_map(dets, truths, len(names))
    confusion = confusion_matrix(dets, truths, len(names), confusion_conf)
    thresholds = runtime_thresholds(names, confusion_conf, obstacle_conf)
    result = EvalResult(
        names,
        ap50,
        map50,
        map50_95,
        coco50,
        confusion,
        curves,
        thresholds,
        recall_target,
        precision_floor,
    )
    return result, dets


def usefulness_warnings(result: EvalResult, confusion_conf: float) -> list[str]:
    """What in an evaluation says the model is of no use: no detection at all, none at the
    runtime's confidence (``confusion_conf``), a class whose AP@0.5 is 0."""
    out: list[str] = []
    detections = sum(len(c.scores) for c in result.curves)
    n_classes = len(result.class_names)
    confident = int(result.confusion[:, :n_classes].sum())
    if detections == 0:
        out.append(
            "the model detects nothing on this split (no box above the evaluation threshold): "
            "it is untrained or its training collapsed; check the trainer's warnings and its "
            "start weights"
        )
    elif confident == 0:
        out.append(
            f"no detection reaches confidence {confusion_conf:g} (the runtime's threshold): on "
            f"the robot this model reports no berries ({detections} weaker detections)"
        )
    for name, ap, curve in zip(result.class_names, result.ap50, result.curves, strict=True):
        if ap == 0.0 and curve.n_truth > 0:
            out.append(f"AP@0.5 of {name!r} is 0: none of its {curve.n_truth} boxes is found")
    return out


def _point_label(result: EvalResult, key: str) -> str:
    if key == "recall_target":
        return f"recall >= {100 * result.recall_target:.0f}%"
    if key == "precision_floor":
        return f"precision >= {100 * result.precision_floor:.0f}%"
    return key


def operating_point_lines(result: EvalResult) -> list[str]:
    """The table ``strawpick eval detector`` prints: one row per class and operating point
    (at the class's runtime threshold, at the threshold reaching the recall target, at the
    highest recall over the precision floor)."""
    lines = [f"{'class':<12} {'operating point':<16} {'thresh':>6} {'recall':>7} {'precision':>9}"]
    for name, points in zip(result.class_names, result.operating_points(), strict=True):
        for key, p in points.items():
            label = _point_label(result, key)
            if p is None:
                lines.append(f"{name:<12} {label:<16} not reached on this curve")
                continue
            lines.append(
                f"{name:<12} {label:<16} {p.threshold:>6.2f} {100 * p.recall:>6.1f}% "
                f"{100 * p.precision:>8.1f}%  ({p.true_positives} of {p.n_truth} boxes, "
                f"{p.detections} detections)"
            )
    return lines


def write_eval_outputs(
    result: EvalResult,
    dets: Sequence[Detections],
    tds: DetectionTorchDataset,
    out: Path,
    plot: bool = True,
) -> dict[str, Path]:
    """metrics.json, detections.json (original pixels) and (``plot``) pr_curves.png in ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    names = result.class_names
    metrics = {
        **result.summary(),
        "confusion": result.confusion.tolist(),
        "confusion_labels": [*names, "none"],
        "ap_method": "VOC all-point interpolation, IoU >= 0.5",
        "recall_target": result.recall_target,
        "precision_floor": result.precision_floor,
        "operating_points": {
            name: {k: (p.as_dict() if p is not None else None) for k, p in points.items()}
            for name, points in zip(names, result.operating_points(), strict=True)
        },
    }
    paths = {"metrics": out / "metrics.json", "detections": out / "detections.json"}
    paths["metrics"].write_text(json.dumps(metrics, indent=2))
    records = []
    for s, d in zip(tds.ds.samples, dets, strict=True):
        for b, sc, c in zip(d.boxes_xyxy, d.scores, d.classes, strict=True):
            records.append(
                {
                    "image": s.image,
                    "class": names[int(c)],
                    "class_id": int(c),
                    "score": round(float(sc), 5),
                    "box_xyxy": [round(float(v), 2) for v in b],
                }
            )
    paths["detections"].write_text(json.dumps(records))
    if plot:
        marks = [
            [(_point_label(result, k), p) for k, p in pts.items() if p is not None]
            for pts in result.operating_points()
        ]
        paths["pr_curves"] = plot_pr_curves(result.curves, names, out / "pr_curves.png", marks)
    return paths


def load_model_weights(model: Darknet, path: Path) -> None:
    """Weights from a strawpick checkpoint (``.pt``: the EMA weights when it holds them) or a
    darknet ``.weights`` file."""
    if path.suffix == ".pt":
        model.load_state_dict(detector_weights(read_checkpoint_of(path, DETECTOR_TRAINING))[0])
    else:
        load_darknet_weights(model, path)


def eval_detector(config: EvalConfig) -> tuple[EvalResult, dict[str, Path]]:
    """``strawpick eval detector``: evaluate ``config.weights`` on a dataset split and write
    metrics.json, detections.json and pr_curves.png into ``config.out``."""
    cfg, model, n_classes = build.load_network(config.cfg)
    ds = read_dataset(config.data)
    check_classes(ds, n_classes, config.cfg)
    ds = build.subset(ds, config.split, fallback_all=True)
    load_model_weights(model, Path(config.weights))
    device = torch.device(config.device)
    model.to(device)
    net_wh = (config.width or cfg.net.width, config.height or cfg.net.height)
    tds = build.eval_dataset(ds, cfg, net_wh)
    result, dets = evaluate(
        model,
        model.heads,
        tds,
        device,
        config.conf_thresh,
        config.nms_iou,
        config.confusion_conf,
        config.obstacle_conf,
        config.recall_target,
        config.precision_floor,
    )
    return result, write_eval_outputs(result, dets, tds, Path(config.out))
