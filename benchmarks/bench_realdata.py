"""Recall of labelled ripe berries on real photos: how far a detector carries from sim to real.

The photos are the public Roboflow export in ``../shared/realdata/straw-detect-um7ho`` (302
phone photos, 640 x 640, CC BY 4.0; read its README): every box is on a red berry and labels are
partial, so every label is read as ripe (``--class-map 0=ripe`` through the project's own
``data.yaml`` reader, ``datasets/yolo_yaml.py``), and only the recall of the labelled berries
means something. A labelled berry is found when a ripe detection scoring over the threshold
overlaps it with IoU >= 0.5 (greedy one-to-one matching by descending score, as AP@0.5 matches:
``strawpick.metrics.class_curve``). Detections run once at the lowest threshold asked; a higher
threshold keeps a subset (per-class NMS commutes with the threshold).

Printed per threshold (the runtime's ripe threshold 0.7, and 0.25 for reference): recall, ripe
and unripe detections per image (the photos' unripe berries are never labelled, so unripe
detections are only counted), and the median box height / width of the matched detections, of
the labelled berries they found, and of all labelled berries.

**The held-out split** (for fine-tuning on these photos): photos of one session share a naming
run (``IMG_NNNN``), close numbers being near-duplicates. The numbering has one wide gap inside
the export, from IMG_3113 to IMG_3139; every photo numbered :data:`HELDOUT_FROM` (3139) or more
is held out (65 photos, 254 boxes), the others (237 photos, 1,238 boxes, numbered up to 3113)
are for training. A name without an ``IMG_NNNN`` number goes to training. ``--split`` picks
``all`` (default), ``heldout`` or ``train``; ``--write-train DIR`` writes the training part as
a YOLO dataset folder (classes ``ripe, unripe``, every image in ``train.txt``) for ``strawpick
train detector --data DIR``; hold validation images out of it with ``strawpick data split DIR
--valid-fraction F --overwrite``, and measure the result here with ``--split heldout``.

Models: ``--model`` an ONNX detector (the runtime's ``OnnxDetector``, its own input size), a
darknet ``.weights`` (with ``--cfg``, default the bundled yolov4-tiny-strawberry) or a training
checkpoint ``.pt`` (its own cfg), both run by the torch detector at ``--size`` (default the
model's: 256 for the shipped weights, a checkpoint's training size, else the cfg's). Default:
the shipped ``models/zoo/yolov4-tiny-strawberry.weights`` at 256.

    .venv/bin/python benchmarks/bench_realdata.py [--model M] [--cfg CFG] [--size N]
        [--split all|heldout|train] [--thresholds 0.7,0.25] [--data DIR] [--write-train DIR]

Without the photos (no ``../shared``) it says so and exits 0.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from strawpick.constants import AP_IOU, DETECTION_CONFIDENCE
from strawpick.datasets import DetectionSet
from strawpick.datasets.formats import read_dataset, write_dataset
from strawpick.datasets.split import write_split
from strawpick.geometry import iou_matrix_xyxy
from strawpick.metrics import GroundTruth, class_curve, operating_point
from strawpick.types import Detections

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "realdata" / "straw-detect-um7ho"
#: every photo numbered this or more is held out (the first photo after the numbering gap
#: IMG_3113 -> IMG_3139 of the export's train split)
HELDOUT_FROM = 3139
REFERENCE = 0.25
SPLITS = ("all", "heldout", "train")
_NUMBER = re.compile(r"IMG_(\d+)", re.IGNORECASE)

Detect = Callable[[Sequence[np.ndarray]], list[Detections]]


def photo_number(image: str) -> int | None:
    """The ``IMG_NNNN`` number of an image path (its file name), None without one."""
    match = _NUMBER.search(Path(image).name)
    return int(match.group(1)) if match else None


def is_heldout(image: str) -> bool:
    """Whether the photo ``image`` is in the held-out split (numbered HELDOUT_FROM or more)."""
    number = photo_number(image)
    return number is not None and number >= HELDOUT_FROM


def select_split(ds: DetectionSet, split: str) -> DetectionSet:
    """The photos of ``split`` (``all``, ``heldout`` or ``train``), sorted by path."""
    if split not in SPLITS:
        raise ValueError(f"split {split!r}: one of {SPLITS}")
    keep = sorted(
        (s for s in ds.samples if split == "all" or is_heldout(s.image) == (split == "heldout")),
        key=lambda s: s.image,
    )
    return DetectionSet(ds.root, ds.class_names, tuple(keep))


def read_photos(data: Path) -> DetectionSet:
    """The export at ``data`` with every box read as ripe (``--class-map 0=ripe``)."""
    return read_dataset(data, class_map={"0": "ripe"})


def write_train(ds: DetectionSet, out: Path) -> Path:
    """The training part of ``ds`` as a YOLO dataset folder at ``out`` (a new folder), every
    image listed in ``train.txt``."""
    train = select_split(ds, "train")
    images = tuple(s.image for s in train.samples)
    write_dataset(DetectionSet(train.root, train.class_names, train.samples), out, "yolo")
    written = DetectionSet(out, train.class_names, train.samples, {"train": images})
    write_split(written, "yolo", overwrite=True)
    return out


def onnx_detector(path: Path, low: float) -> tuple[Detect, tuple[str, ...], tuple[int, int]]:
    from strawpick.runtime.detector import DetectorConfig, OnnxDetector

    det = OnnxDetector(path, DetectorConfig(conf_threshold=low, obstacle_threshold=low))
    return det.detect_batch, det.class_names, (det.meta.input_width, det.meta.input_height)


def torch_detector(
    weights: Path | None, cfg: str | None, size: tuple[int, int] | None, low: float
) -> tuple[Detect, tuple[str, ...], tuple[int, int]]:
    import torch

    from strawpick.models.checkpoint import load_detector, load_state_into
    from strawpick.models.darknet import Darknet
    from strawpick.models.inference import DetectOptions, default_threads, detect
    from strawpick.models.weights import load_darknet_weights
    from strawpick.models.zoo import (
        SHIPPED_CFG,
        SHIPPED_SIZE,
        SHIPPED_WEIGHTS,
        load_names,
        names_path,
        resolve_cfg,
    )

    torch.set_num_threads(default_threads())
    names = load_names(names_path())
    if weights is None:
        weights, cfg, size = SHIPPED_WEIGHTS, cfg or SHIPPED_CFG, size or SHIPPED_SIZE
    if weights.suffix == ".pt":
        model, data = load_detector(str(weights))
        if cfg is not None:
            other = Darknet.from_file(str(resolve_cfg(cfg)))
            load_state_into(other, model.state_dict(), str(weights), data.get("cfg_source"))
            model = other
        names = tuple(data.get("class_names") or names)
        train = data.get("config") or {}
        if size is None and train.get("width") and train.get("height"):
            size = (int(train["width"]), int(train["height"]))
    else:
        model = Darknet.from_file(str(resolve_cfg(cfg or SHIPPED_CFG)))
        load_darknet_weights(model, str(weights))
    model.eval()
    size = size or (model.net.width, model.net.height)
    options = DetectOptions(conf=low, size=size)
    return (lambda images: detect(model, images, options)), names, size


@dataclass(frozen=True)
class Row:
    threshold: float
    recall: float
    found: int
    labelled: int
    ripe_per_image: float
    unripe_per_image: float
    hw_matched: float
    hw_found: float
    hw_labelled: float


def _median_hw(boxes: np.ndarray) -> float:
    if len(boxes) == 0:
        return float("nan")
    boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
    return float(
        np.median((boxes[:, 3] - boxes[:, 1]) / np.maximum(boxes[:, 2] - boxes[:, 0], 1e-9))
    )


def matches(
    det: Detections, truth: GroundTruth, ripe: int, threshold: float
) -> list[tuple[int, int]]:
    """(detection, labelled box) pairs of one image: its ripe detections over ``threshold`` in
    descending score, each matched to its highest-IoU unmatched labelled box at IoU >= 0.5."""
    rows = [i for i in np.argsort(-det.scores, kind="stable") if det.classes[i] == ripe]
    rows = [i for i in rows if det.scores[i] > threshold]
    taken: set[int] = set()
    pairs = []
    if len(truth.boxes_xyxy) == 0:
        return pairs
    for i in rows:
        ious = iou_matrix_xyxy(det.boxes_xyxy[i : i + 1], truth.boxes_xyxy)[0]
        ious[list(taken)] = -1.0
        best = int(np.argmax(ious))
        if ious[best] >= AP_IOU:
            taken.add(best)
            pairs.append((int(i), best))
    return pairs


def measure(
    dets: Sequence[Detections],
    truths: Sequence[GroundTruth],
    names: Sequence[str],
    thresholds: Sequence[float],
) -> list[Row]:
    """One :class:`Row` per threshold; every labelled box is a ripe berry."""
    lower = [n.strip().lower() for n in names]
    ripe = lower.index("ripe")
    unripe = lower.index("unripe") if "unripe" in lower else -1
    labelled = [t.boxes_xyxy.reshape(-1, 4) for t in truths]
    ripe_truths = [
        GroundTruth(b, np.full(len(b), ripe), t.width, t.height)
        for b, t in zip(labelled, truths, strict=True)
    ]
    curve = class_curve(dets, ripe_truths, ripe)
    rows = []
    for threshold in thresholds:
        point = operating_point(curve, threshold)
        matched, found = [], []
        for d, t in zip(dets, ripe_truths, strict=True):
            for i, j in matches(d, t, ripe, threshold):
                matched.append(d.boxes_xyxy[i])
                found.append(t.boxes_xyxy[j])
        assert len(matched) == point.true_positives, (len(matched), point.true_positives)
        n = max(len(dets), 1)
        rows.append(
            Row(
                threshold,
                point.recall,
                point.true_positives,
                point.n_truth,
                sum(int(((d.classes == ripe) & (d.scores > threshold)).sum()) for d in dets) / n,
                sum(int(((d.classes == unripe) & (d.scores > threshold)).sum()) for d in dets) / n,
                _median_hw(np.array(matched)),
                _median_hw(np.array(found)),
                _median_hw(np.concatenate(labelled) if labelled else np.zeros((0, 4))),
            )
        )
    return rows


def table(rows: Sequence[Row]) -> str:
    head = (
        f"{'thresh':>6} {'recall':>7} {'found':>11} {'ripe/img':>8} {'unripe/img':>10} "
        f"{'h/w matched':>11} {'h/w found':>9} {'h/w labelled':>12}"
    )
    lines = [head]
    for r in rows:
        lines.append(
            f"{r.threshold:>6.2f} {100 * r.recall:>6.1f}% {f'{r.found}/{r.labelled}':>11} "
            f"{r.ripe_per_image:>8.2f} {r.unripe_per_image:>10.2f} {r.hw_matched:>11.2f} "
            f"{r.hw_found:>9.2f} {r.hw_labelled:>12.2f}"
        )
    return "\n".join(lines)


def _size(text: str) -> tuple[int, int]:
    parts = text.lower().split("x")
    w, h = int(parts[0]), int(parts[-1])
    if min(w, h) < 32 or w % 32 or h % 32 or len(parts) > 2:
        raise argparse.ArgumentTypeError(f"{text!r}: N or WxH, multiples of 32")
    return w, h


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--data", type=Path, default=DATA, help="the export (default ../shared/...)")
    p.add_argument("--model", type=Path, help=".onnx, .weights or .pt (default: the shipped)")
    p.add_argument("--cfg", help="cfg of a .weights (default yolov4-tiny-strawberry)")
    p.add_argument("--size", type=_size, help="torch input N or WxH (default: the model's)")
    p.add_argument("--split", choices=SPLITS, default="all")
    p.add_argument(
        "--thresholds",
        default=f"{DETECTION_CONFIDENCE:g},{REFERENCE:g}",
        help="comma list (default: the runtime's ripe threshold and %(default)s)",
    )
    p.add_argument("--write-train", type=Path, help="write the train split as a YOLO dataset")
    p.add_argument("--limit", type=int, default=0, help="first N photos only (0: all)")
    args = p.parse_args(argv)
    if not (args.data / "data.yaml").is_file():
        print(f"no real photos at {args.data} (../shared/realdata): skipped")
        return 0
    ds = read_photos(args.data)
    if args.write_train is not None:
        out = write_train(ds, args.write_train)
        n = len(select_split(ds, "train").samples)
        print(f"wrote the train split ({n} photos) as a YOLO dataset: {out}")
        return 0
    photos = select_split(ds, args.split)
    samples = photos.samples[: args.limit] if args.limit > 0 else photos.samples
    thresholds = sorted({float(t) for t in args.thresholds.split(",") if t.strip()}, reverse=True)
    low = min(thresholds)
    if args.model is not None and args.model.suffix == ".onnx":
        if args.size is not None or args.cfg is not None:
            print(
                "--size and --cfg are for .weights / .pt models (an ONNX file has its size)",
                file=sys.stderr,
            )
            return 2
        detect, names, size = onnx_detector(args.model, low)
        engine = "onnxruntime"
    else:
        detect, names, size = torch_detector(args.model, args.cfg, args.size, low)
        engine = "torch"
    model = args.model or "the shipped yolov4-tiny-strawberry.weights"
    print(f"{model} ({engine}) at {size[0]} x {size[1]}; classes {list(names)}")
    n_boxes = sum(len(s.boxes_xyxy) for s in samples)
    print(
        f"{args.data}: split {args.split}, {len(samples)} photos, {n_boxes} labelled ripe berries"
    )
    dets: list[Detections] = []
    truths: list[GroundTruth] = []
    for s in samples:
        bgr = cv2.imread(str(photos.root / s.image), cv2.IMREAD_COLOR)
        if bgr is None:
            raise OSError(f"{photos.root / s.image}: cannot read the image")
        dets.extend(detect([np.ascontiguousarray(bgr[:, :, ::-1])]))
        truths.append(GroundTruth(s.boxes_xyxy.reshape(-1, 4), s.classes, s.width, s.height))
    print(table(measure(dets, truths, names, thresholds)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
