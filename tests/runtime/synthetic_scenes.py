"""Synthetic RGB-D frames with known geometry for the perception tests (ray-cast spheres)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strawpick.geometry import Intrinsics

INTR = Intrinsics(640, 480, 615.0, 615.0, 320.0, 240.0)
RED = (200, 20, 30)
GREEN = (40, 170, 50)
BACKGROUND = (90, 70, 50)  # brown, neither red nor green in HSV


@dataclass(frozen=True)
class Sphere:
    centre: tuple[float, float, float]  # camera frame, metres
    radius: float
    rgb: tuple[int, int, int]


def render(spheres: list[Sphere], intr: Intrinsics = INTR, far: float = 0.0):
    """(H, W, 3) uint8 colour and (H, W) float32 depth (z, metres) by ray casting pixel centres.

    Background depth is ``far`` (0 = no reading). Also returns one (4,) xyxy box per sphere:
    the tight box around its visible-or-hidden silhouette (pixel edges).
    """
    v, u = np.mgrid[0 : intr.height, 0 : intr.width].astype(np.float64) + 0.5
    rays = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u)], -1)
    color = np.empty((intr.height, intr.width, 3), np.uint8)
    color[:] = BACKGROUND
    depth = np.full((intr.height, intr.width), np.inf)
    boxes = []
    for s in spheres:
        c = np.asarray(s.centre)
        a = np.sum(rays**2, -1)
        b = -2 * rays @ c
        disc = b**2 - 4 * a * (c @ c - s.radius**2)
        hit = disc >= 0
        t = np.where(hit, (-b - np.sqrt(np.where(hit, disc, 0))) / (2 * a), np.inf)
        vs, us = np.nonzero(hit)
        boxes.append(np.array([us.min(), vs.min(), us.max() + 1, vs.max() + 1], np.float64))
        nearer = t < depth
        depth = np.where(nearer, t, depth)
        color[nearer] = s.rgb
    depth = np.where(np.isfinite(depth), depth, far).astype(np.float32)
    return color, depth, np.array(boxes)
