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


class BlobDetector:
    """A deterministic image-based stand-in for YOLO: red and green connected blobs -> boxes.

    Class 0 (ripe) for red blobs, 1 (unripe) for green ones; score 0.9.
    """

    def __init__(self, min_area: int = 30) -> None:
        self.min_area = min_area

    def detect(self, color_rgb):
        import cv2

        from strawpick.types import Detections

        boxes, classes = [], []
        for cls, rgb in ((0, RED), (1, GREEN)):
            mask = np.all(color_rgb == rgb, -1).astype(np.uint8)
            n, _, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
            for x, y, w, h, area in stats[1:n]:
                if area >= self.min_area:
                    boxes.append([x, y, x + w, y + h])
                    classes.append(cls)
        boxes = np.array(boxes, np.float32).reshape(-1, 4)
        return Detections(boxes, np.full(len(boxes), 0.9, np.float32), np.array(classes, np.int64))


class SceneCamera:
    """A Camera over a list of scenes (lists of spheres), depth rounded to the millimetre."""

    def __init__(self, scenes, intr: Intrinsics = INTR, dt: float = 1 / 30) -> None:
        self.scenes, self._intr, self.dt, self.index = list(scenes), intr, dt, 0

    @property
    def intrinsics(self) -> Intrinsics:
        return self._intr

    def grab(self):
        from strawpick.runtime.camera_recording import depth_from_mm, depth_to_mm
        from strawpick.types import RGBDFrame

        color, depth, _ = render(self.scenes[self.index], self._intr)
        frame = RGBDFrame(
            color, depth_from_mm(depth_to_mm(depth)), self.index * self.dt, self._intr
        )
        self.index += 1
        return frame

    def close(self) -> None:
        pass
