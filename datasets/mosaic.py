"""darknet's 4-image mosaic (``mosaic=1``): four augmented network-size images, one quadrant
of each, around a random centre.

As in darknet's ``load_data_detection``: the centre ``(cut_x, cut_y)`` is drawn uniformly in the
middle 60 % of the network input; tile k (0 top-left, 1 top-right, 2 bottom-left, 3
bottom-right) is its own augmented image at network size (crop drawn with
``draw_params(..., mosaic_index=k)``), of which the part facing the mosaic centre is copied,
moved inward by the padding its crop added so that padding stays out of the picture. Boxes move
with their tile and are clipped to the whole image (darknet's default, ``mosaic_bound=0``: a box
may reach past its tile's edge) or to their quadrant (``mosaic_bound=1``); boxes under a pixel
wide or high are dropped.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from strawpick.datasets.augment import AugmentParams

MIN_OFFSET = 0.2


@dataclass(frozen=True)
class Tile:
    """One augmented image at network size and what made it.

    image: (net_h, net_w, 3) uint8. boxes_xyxy: (N, 4) network pixels. classes: (N,) int64.
    params: the crop draw. source_wh: the original image size (width, height).
    """

    image: np.ndarray
    boxes_xyxy: np.ndarray
    classes: np.ndarray
    params: AugmentParams
    source_wh: tuple[int, int]


def draw_cut(rng: np.random.Generator, net_wh: tuple[int, int]) -> tuple[int, int]:
    """The mosaic centre, darknet's ``rand_int(w * 0.2, w * (1 - 0.2))`` (both ends included)."""
    w, h = net_wh
    cut_x = int(rng.integers(int(w * MIN_OFFSET), int(w * (1 - MIN_OFFSET)) + 1))
    cut_y = int(rng.integers(int(h * MIN_OFFSET), int(h * (1 - MIN_OFFSET)) + 1))
    return cut_x, cut_y


def _shifts(tile: Tile, cut: tuple[int, int], net_wh: tuple[int, int]) -> tuple[int, ...]:
    w, h = net_wh
    ow, oh = tile.source_wh
    p = tile.params
    pleft, pright = (p.pright, p.pleft) if p.flip else (p.pleft, p.pright)
    left = min(cut[0], max(0, int(-pleft * w / ow)))
    top = min(cut[1], max(0, int(-p.ptop * h / oh)))
    right = min(w - cut[0], max(0, int(-pright * w / ow)))
    bot = min(h - cut[1], max(0, int(-p.pbot * h / oh)))
    return left, top, right, bot


def mosaic(
    tiles: Sequence[Tile], cut: tuple[int, int], net_wh: tuple[int, int], bound: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Compose four tiles into one (net_h, net_w, 3) image with its boxes (xyxy network pixels)
    and classes."""
    if len(tiles) != 4:
        raise ValueError(f"mosaic needs 4 tiles, got {len(tiles)}")
    w, h = net_wh
    cx, cy = cut
    out = np.empty((h, w, 3), dtype=np.uint8)
    all_boxes, all_classes = [], []
    for k, tile in enumerate(tiles):
        if tile.image.shape[:2] != (h, w):
            raise ValueError(f"tile {k}: image {tile.image.shape[:2]} is not {(h, w)}")
        left, top, right, bot = _shifts(tile, cut, net_wh)
        src_x = w - cx - right if k in (0, 2) else left
        src_y = h - cy - bot if k in (0, 1) else top
        dst_x0, dst_x1 = (0, cx) if k in (0, 2) else (cx, w)
        dst_y0, dst_y1 = (0, cy) if k in (0, 1) else (cy, h)
        tw, th = dst_x1 - dst_x0, dst_y1 - dst_y0
        out[dst_y0:dst_y1, dst_x0:dst_x1] = tile.image[src_y : src_y + th, src_x : src_x + tw]
        boxes = np.asarray(tile.boxes_xyxy, dtype=np.float64).reshape(-1, 4).copy()
        boxes[:, [0, 2]] += dst_x0 - src_x
        boxes[:, [1, 3]] += dst_y0 - src_y
        lo_x, hi_x, lo_y, hi_y = (dst_x0, dst_x1, dst_y0, dst_y1) if bound else (0, w, 0, h)
        boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], lo_x, hi_x)
        boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], lo_y, hi_y)
        keep = (boxes[:, 2] - boxes[:, 0] >= 1) & (boxes[:, 3] - boxes[:, 1] >= 1)
        all_boxes.append(boxes[keep])
        all_classes.append(np.asarray(tile.classes, dtype=np.int64).reshape(-1)[keep])
    return out, np.concatenate(all_boxes), np.concatenate(all_classes)
