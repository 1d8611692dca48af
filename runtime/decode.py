"""Decode the raw ``[yolo]`` heads in numpy, as darknet does and as the model metadata says.

A raw head is the output of the convolution feeding a ``[yolo]`` layer, shape
(B, A, 5 + C, H, W), the third axis being x, y, w, h, objectness, class scores.
darknet's ``[yolo]`` layer (``forward_yolo_layer`` / ``get_yolo_box``):

- ``new_coords=0``: logistic on x, y, objectness and classes; x ← s·x − (s − 1)/2 with
  s = scale_x_y; box centre = (cell + x) · stride; size = exp(w) · anchor.
- ``new_coords=1`` (scaled-YOLOv4, the conv already applies the logistic): no activation in the
  head; x ← s·x − (s − 1)/2; size = (2 w)² · anchor.

Scores are objectness × class probability (darknet's ``prob``), so a score over a threshold
implies an objectness over it, as darknet's two-step test does.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from strawpick.constants import BETA_NMS
from strawpick.runtime.nms import NmsKind, nms
from strawpick.runtime.onnx_meta import HeadMeta


def _sigmoid(x: np.ndarray) -> np.ndarray:
    # exp of a negative magnitude only: no overflow warnings for large logits.
    e = np.exp(-np.abs(x))
    return np.where(x >= 0, 1.0 / (1.0 + e), e / (1.0 + e))


def decode_head(raw: np.ndarray, head: HeadMeta) -> tuple[np.ndarray, np.ndarray]:
    """One raw head (B, A, 5+C, H, W) -> boxes (B, A*H*W, 4) xyxy and scores (B, A*H*W, C).

    Boxes are in network-input pixels; the flattening order is (anchor, row, column).
    """
    raw = np.asarray(raw, dtype=np.float32)
    b, a, ch, h, w = raw.shape
    if a != len(head.anchors):
        raise ValueError(f"decode_head: output has {a} anchors, metadata {len(head.anchors)}")
    s = head.scale_x_y
    if head.new_coords:
        xy = raw[:, :, 0:2]
        conf = raw[:, :, 4:]
    else:
        xy = _sigmoid(raw[:, :, 0:2])
        conf = _sigmoid(raw[:, :, 4:])
    xy = xy * s - (s - 1.0) / 2.0
    gy, gx = np.meshgrid(
        np.arange(h, dtype=np.float32), np.arange(w, dtype=np.float32), indexing="ij"
    )
    cx = (xy[:, :, 0] + gx) * head.stride  # (B, A, H, W)
    cy = (xy[:, :, 1] + gy) * head.stride
    anchors = np.asarray(head.anchors, dtype=np.float32).reshape(1, a, 2, 1, 1)
    if head.new_coords:
        wh = (2.0 * raw[:, :, 2:4]) ** 2 * anchors
    else:
        wh = np.exp(np.minimum(raw[:, :, 2:4], 50.0)) * anchors
    boxes = np.stack(
        [cx - wh[:, :, 0] / 2, cy - wh[:, :, 1] / 2, cx + wh[:, :, 0] / 2, cy + wh[:, :, 1] / 2],
        axis=-1,
    )  # (B, A, H, W, 4)
    scores = conf[:, :, 0:1] * conf[:, :, 1:]  # (B, A, C, H, W)
    scores = np.moveaxis(scores, 2, -1)  # (B, A, H, W, C)
    return boxes.reshape(b, -1, 4), scores.reshape(b, -1, ch - 5)


def decode_heads(
    raws: Sequence[np.ndarray], heads: Sequence[HeadMeta]
) -> tuple[np.ndarray, np.ndarray]:
    """All heads -> boxes (B, N, 4) xyxy input pixels and scores (B, N, C), heads concatenated."""
    if len(raws) != len(heads):
        raise ValueError(f"decode_heads: {len(raws)} outputs but {len(heads)} heads in metadata")
    parts = [decode_head(r, h) for r, h in zip(raws, heads, strict=True)]
    return np.concatenate([p[0] for p in parts], 1), np.concatenate([p[1] for p in parts], 1)


def clip_boxes_batch(boxes_xyxy: np.ndarray, width: int, height: int) -> np.ndarray:
    """(..., 4) xyxy clipped to [0, width] x [0, height] (a new array)."""
    limits = np.array([width, height, width, height], dtype=boxes_xyxy.dtype)
    return np.clip(boxes_xyxy, 0, limits)


def select_detections(
    boxes_xyxy: np.ndarray,
    scores: np.ndarray,
    conf_threshold: float | np.ndarray,
    iou_threshold: float,
    nms_kind: NmsKind = "greedy",
    beta: float = BETA_NMS,
    max_detections: int = 300,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One image's candidates -> the kept (K, 4) boxes, (K,) scores, (K,) int64 classes.

    boxes_xyxy: (N, 4); scores: (N, C). conf_threshold: one threshold for every class, or (C,)
    one per class (:func:`strawpick.runtime.detector.class_thresholds`). As darknet: every
    (box, class) whose score is over its class's threshold is a candidate, then per-class NMS
    (``strawpick.models.inference`` does the same in torch). Rows are first kept where any
    score is over the lowest threshold, then each class's own threshold applies.
    """
    thresholds = np.asarray(conf_threshold, dtype=scores.dtype)
    if thresholds.ndim == 1 and thresholds.shape[0] != scores.shape[-1]:
        raise ValueError(
            f"select_detections: {thresholds.shape[0]} thresholds for {scores.shape[-1]} classes"
        )
    rows = np.nonzero((scores > thresholds.min()).any(axis=-1))[0]
    sub_rows, classes = np.nonzero(scores[rows] > thresholds)
    rows = rows[sub_rows]
    boxes, best = boxes_xyxy[rows], scores[rows, classes]
    keep = nms(boxes, best, classes, iou_threshold, nms_kind, beta, max_detections)
    return (
        boxes[keep].astype(np.float32),
        best[keep].astype(np.float32),
        classes[keep].astype(np.int64),
    )
