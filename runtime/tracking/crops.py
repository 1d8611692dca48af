"""Berry crops for the appearance descriptor: letterboxed, never squashed (numpy + OpenCV).

The descriptor sees each detection as an ``(H, W)`` RGB patch (128x64 by default). A berry is
close to round while the input is twice as high as wide, so stretching the box to the input
would distort every berry differently with its box's shape (and Deep SORT's own crop code
widens each box to the person aspect ratio instead). Here the box's pixels are scaled by one
factor to fit inside the input and the rest is padded with a constant colour, so a berry keeps
its shape. The same function makes the training crops and the runtime crops.
"""

from __future__ import annotations

import math

import cv2
import numpy as np


def crop_letterboxed(
    image: np.ndarray,
    box_xyxy: np.ndarray,
    size_hw: tuple[int, int] = (128, 64),
    pad_value: int = 0,
) -> np.ndarray:
    """One box of ``image`` (H, W, 3) uint8 -> (size_h, size_w, 3) uint8, aspect kept.

    box_xyxy: (4,) pixels; clipped to the image. A box with no pixel inside the image gives an
    all-``pad_value`` patch. The scaled box is centred in the patch.
    """
    out_h, out_w = size_hw
    patch = np.full((out_h, out_w, 3), pad_value, dtype=np.uint8)
    h, w = image.shape[:2]
    # plain floats: this runs once per berry per frame, and numpy scalars cost ~10x more
    x1, y1, x2, y2 = (float(v) for v in box_xyxy)
    if not all(math.isfinite(v) for v in (x1, y1, x2, y2)):
        return patch
    x1, x2 = math.floor(max(x1, 0.0)), math.ceil(min(x2, w))
    y1, y2 = math.floor(max(y1, 0.0)), math.ceil(min(y2, h))
    if x2 <= x1 or y2 <= y1:
        return patch
    region = image[y1:y2, x1:x2]
    scale = min(out_h / region.shape[0], out_w / region.shape[1])
    new_w = max(1, min(out_w, round(region.shape[1] * scale)))
    new_h = max(1, min(out_h, round(region.shape[0] * scale)))
    interp = cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR
    resized = cv2.resize(np.ascontiguousarray(region), (new_w, new_h), interpolation=interp)
    top, left = (out_h - new_h) // 2, (out_w - new_w) // 2
    patch[top : top + new_h, left : left + new_w] = resized.reshape(new_h, new_w, 3)
    return patch


def crop_boxes(
    image: np.ndarray,
    boxes_xyxy: np.ndarray,
    size_hw: tuple[int, int] = (128, 64),
    pad_value: int = 0,
) -> np.ndarray:
    """Every box of (N, 4) xyxy pixels -> (N, size_h, size_w, 3) uint8 letterboxed crops."""
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    out = np.empty((len(boxes), size_hw[0], size_hw[1], 3), dtype=np.uint8)
    for i, box in enumerate(boxes):
        out[i] = crop_letterboxed(image, box, size_hw, pad_value)
    return out


def crops_to_input(crops: np.ndarray) -> np.ndarray:
    """(N, H, W, 3) uint8 RGB crops -> (N, 3, H, W) float32 in [0, 1], the descriptor's input."""
    return np.ascontiguousarray(crops.transpose(0, 3, 1, 2), dtype=np.float32) / 255.0
