"""darknet's anchor computation (``darknet detector calc_anchors``) and writing anchors into a
cfg.

As darknet does it: every box's (w, h), normalised to its image, times the network size; the
initial centres are distinct boxes drawn at random; k-means with the distance 1 - IoU of
centre-aligned boxes (each box to its nearest centre, each centre to the mean of its boxes, an
empty cluster keeping its centre) until no assignment changes, at most 1000 rounds; the centres
sorted by area, smallest first; the average IoU of each box with its nearest anchor reported.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from strawpick.atomic import atomic_write
from strawpick.datasets.types import DetectionSet
from strawpick.errors import InvalidInputError


@dataclass(frozen=True)
class AnchorResult:
    """anchors: (k, 2) (w, h) network pixels, smallest area first. avg_iou: 0..1."""

    anchors: np.ndarray
    avg_iou: float
    n_boxes: int
    iterations: int

    def cfg_value(self, net_w: int) -> str:
        """darknet's ``anchors=`` text: integers for a network wider than 32, else 4 decimals."""
        fmt = "{:.0f},{:.0f}" if net_w > 32 else "{:.4f},{:.4f}"
        return ", ".join(fmt.format(w, h) for w, h in self.anchors)


def box_sizes(ds: DetectionSet, net_w: int, net_h: int) -> np.ndarray:
    """(N, 2) every box's (w, h) relative to its image, times the network size."""
    sizes = [
        np.stack(
            [
                (s.boxes_xyxy[:, 2] - s.boxes_xyxy[:, 0]) / s.width * net_w,
                (s.boxes_xyxy[:, 3] - s.boxes_xyxy[:, 1]) / s.height * net_h,
            ],
            axis=1,
        )
        for s in ds.samples
        if len(s.classes)
    ]
    return np.concatenate(sizes) if sizes else np.zeros((0, 2))


def iou_wh(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 2) and (K, 2) sizes -> (N, K) IoU of centre-aligned boxes."""
    inter = np.minimum(a[:, None, 0], b[None, :, 0]) * np.minimum(a[:, None, 1], b[None, :, 1])
    union = (a[:, 0] * a[:, 1])[:, None] + (b[:, 0] * b[:, 1])[None, :] - inter
    return inter / union


def unowned_anchors(
    sizes: np.ndarray, anchors: np.ndarray, masks: list[tuple[int, ...]]
) -> list[tuple[int, float]]:
    """Anchors that no [yolo] layer's ``mask`` holds, each with the fraction of the boxes
    ``sizes`` ((N, 2) network pixels) whose best anchor it is.

    darknet makes a truth the responsibility of its best anchor over *all* anchors, and of no
    prediction when that anchor is in no layer's mask (unless ``iou_thresh`` adds others), so
    those boxes train nothing. darknet's yolov4-tiny.cfg leaves its smallest anchor out
    (``mask = 1,2,3`` and ``3,4,5``): at a small network size small objects fall there.
    """
    owned = {a for m in masks for a in m}
    if not len(sizes):
        return []
    best = np.argmax(iou_wh(sizes, anchors), axis=1)
    return [(a, float(np.mean(best == a))) for a in range(len(anchors)) if a not in owned]


def unowned_warning(sizes: np.ndarray, anchors: np.ndarray, masks: list[tuple[int, ...]]) -> str:
    """One line naming the unowned anchors that own at least 1% of the boxes, or ''."""
    lost = [(a, f) for a, f in unowned_anchors(sizes, anchors, masks) if f >= 0.01]
    if not lost:
        return ""
    parts = ", ".join(
        f"anchor {a} ({anchors[a][0]:.0f}x{anchors[a][1]:.0f}) is the best anchor of "
        f"{100 * f:.1f}% of the boxes"
        for a, f in lost
    )
    return (
        f"{parts} but is in no [yolo] mask, so those boxes train no prediction; recompute the "
        "anchors for this size (strawpick data anchors) or put the anchor in a mask"
    )


def kmeans_iou(
    sizes: np.ndarray, k: int, rng: np.random.Generator, max_iter: int = 1000
) -> tuple[np.ndarray, int]:
    """darknet's ``do_kmeans`` on (N, 2) sizes: (k, 2) centres (unsorted) and the rounds run."""
    n = len(sizes)
    if n < k:
        raise InvalidInputError(f"{n} boxes are too few for {k} anchors")
    centers = sizes[rng.permutation(n)[:k]].astype(np.float64)
    assignment = np.zeros(n, dtype=np.int64)
    first = True
    for it in range(max_iter):
        new = np.argmax(iou_wh(sizes, centers), axis=1)  # min of 1 - IoU, first on ties
        if not first and np.array_equal(new, assignment):
            return centers, it
        first = False
        assignment = new
        for j in range(k):
            members = sizes[assignment == j]
            if len(members):
                centers[j] = members.mean(axis=0)
    return centers, max_iter


def calc_anchors(ds: DetectionSet, k: int, net_w: int, net_h: int, seed: int = 0) -> AnchorResult:
    """k anchors for ``ds`` at a ``net_w`` x ``net_h`` network."""
    sizes = box_sizes(ds, net_w, net_h)
    sizes = sizes[(sizes[:, 0] > 0) & (sizes[:, 1] > 0)]
    centers, iterations = kmeans_iou(sizes, k, np.random.default_rng(seed))
    centers = centers[np.argsort(centers[:, 0] * centers[:, 1], kind="stable")]
    avg_iou = float(np.mean(np.max(iou_wh(sizes, centers), axis=1)))
    return AnchorResult(centers, avg_iou, len(sizes), iterations)


def _key(line: str) -> str:
    text = "".join(line.split())
    return text.split("=", 1)[0] if "=" in text and text[0] not in "#;" else ""


Bounds = tuple[str, int, int]  # section kind, header line index, end line index


def _sections(lines: list[str]) -> list[Bounds]:
    heads = [
        (ln.strip().strip("[] \t\r\n").lower(), i)
        for i, ln in enumerate(lines)
        if ln.strip().startswith("[")
    ]
    ends = [i for _, i in heads[1:]] + [len(lines)]
    return [(kind, start, end) for (kind, start), end in zip(heads, ends, strict=True)]


def _value(lines: list[str], section: Bounds, key: str) -> str | None:
    for line in lines[section[1] : section[2]]:
        if _key(line) == key:
            return "".join(line.split()).split("=", 1)[1].split("#", 1)[0]
    return None


def _plan_masks(
    lines: list[str], bounds: list[Bounds], k: int
) -> tuple[dict[int, str], dict[int, int]]:
    """New ``mask=`` per [yolo] header line and ``filters=`` per feeding [convolutional]."""
    yolos = [b for b in bounds if b[0] == "yolo"]
    if k % len(yolos):
        raise InvalidInputError(f"{k} anchors cannot be shared by {len(yolos)} [yolo] layers")
    per = k // len(yolos)

    def first_mask(b: Bounds) -> int:
        return min(int(v) for v in (_value(lines, b, "mask") or "0").split(","))

    masks, filters = {}, {}
    for rank, b in enumerate(sorted(yolos, key=first_mask)):
        masks[b[1]] = ",".join(str(rank * per + j) for j in range(per))
        classes = int(_value(lines, b, "classes") or 20)
        convs = [c for c in bounds if c[0] in ("convolutional", "conv") and c[1] < b[1]]
        if not convs:
            raise InvalidInputError("no [convolutional] before a [yolo] layer")
        filters[convs[-1][1]] = per * (classes + 5)
    return masks, filters


def rewrite_cfg_anchors(text: str, anchors_value: str, k: int) -> str:
    """The cfg text with every [yolo] section's ``anchors=`` and ``num=`` replaced.

    When ``k`` differs from the cfg's ``num``, each [yolo] layer gets ``k / layers`` anchors:
    masks are reassigned in order of the layers' original smallest mask index (so the layer that
    had the smallest anchors keeps the smallest) and the ``filters=`` of the convolution feeding
    each [yolo] layer becomes ``(k / layers) * (classes + 5)``.
    """
    lines = text.splitlines(keepends=True)
    bounds = _sections(lines)
    yolos = [b for b in bounds if b[0] == "yolo"]
    if not yolos:
        raise InvalidInputError("the cfg has no [yolo] section")
    same = k == int(_value(lines, yolos[0], "num") or 1)
    new_masks, new_filters = ({}, {}) if same else _plan_masks(lines, bounds, k)
    out = list(lines)
    for kind, start, end in bounds:
        seen = set()
        for i in range(start + 1, end):
            key = _key(lines[i])
            seen.add(key)
            if kind == "yolo" and key == "anchors":
                out[i] = f"anchors = {anchors_value}\n"
            elif kind == "yolo" and key == "num":
                out[i] = f"num={k}\n"
            elif kind == "yolo" and key == "mask" and start in new_masks:
                out[i] = f"mask = {new_masks[start]}\n"
            elif key == "filters" and start in new_filters:
                out[i] = f"filters={new_filters[start]}\n"
        if kind == "yolo":
            missing = [f"anchors = {anchors_value}"] if "anchors" not in seen else []
            missing += [f"num={k}"] if "num" not in seen else []
            if "mask" not in seen and start in new_masks:
                missing.append(f"mask = {new_masks[start]}")
            out[start] = out[start] + "".join(f"{m}\n" for m in missing)
    return "".join(out)


def write_cfg_anchors(cfg_path: Path, out_path: Path, result: AnchorResult, net_w: int) -> Path:
    """Write ``cfg_path`` with the new anchors to ``out_path`` (atomically), checking that the
    result still parses."""
    from strawpick.models.cfg import parse_cfg

    text = rewrite_cfg_anchors(
        Path(cfg_path).read_text(), result.cfg_value(net_w), len(result.anchors)
    )
    parse_cfg(text, str(out_path))
    return atomic_write(Path(out_path), text)
