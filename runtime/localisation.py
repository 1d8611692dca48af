"""3D boxes of detected berries from an RGB-D frame, as the paper's Section 2.2.3 does it.

Per detection box:

1. colour step: keep the pixels of the berry's colour in HSV (red for ripe, green for unripe),
   which drops the leaves, stems and berries of the other colour that occlude it;
2. depth step: of those, keep the pixels with a valid depth (D435 zeros, NaNs and readings
   outside ``[min_depth, max_depth]`` dropped);
3. the mean depth of the kept pixels is the berry's depth; with fewer than ``min_pixels`` (or
   ``min_fraction`` of the box) kept, the berry is *not localised* rather than placed at a
   wrong depth;
4. the box's top-left and bottom-right corners are de-projected with the intrinsics at the
   depth of the berry's centre plane (below), giving the length (x) and height (y); the width
   equals the length (symmetry);
5. the 3D box (camera frame) goes to the arm frame through the 4x4 camera -> arm extrinsic.

The mean depth is that of the visible front surface. For a sphere of radius r seen from the
front it lies r/3 behind the nearest point, i.e. 2r/3 before the centre, so the box centre is
placed ``centre_behind_surface`` x length (default 1/3 = 2r/3 / 2r) behind the mean depth,
and the corners are de-projected at that centre depth (the image box is the silhouette of the
berry, which lies in its centre plane). ``centre_behind_surface = 0`` is the paper's literal
reading: corners de-projected at the mean depth, box centred there; it places off-axis berries
up to (2r/3)/z of their lateral offset too close to the optical axis.

Everything is vectorised over boxes: per colour, the pixels of its boxes (colour and depth) are
copied into one strip each, converted to HSV and thresholded in one call each, and per-box pixel
counts and depth sums are segment sums over the strip, so the cost follows the berries' pixel
area (about 50k pixels for 30 berries) rather than the frame's.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from strawpick.config import check_range, spec
from strawpick.geometry import Intrinsics, transform_points


@dataclass(frozen=True)
class LocalisationConfig:
    """Colour thresholds in OpenCV's 8-bit HSV (H in 0..180, i.e. degrees / 2; S, V in 0..255).

    Red (ripe) wraps around H = 0: a pixel is red when H <= ripe_hue_max or H >= ripe_hue_min.
    Green (unripe) is unripe_hue_min <= H <= unripe_hue_max. Both need S >= min_saturation and
    V >= min_value (dark and washed-out pixels carry no reliable hue).
    """

    ripe_hue_max: int = spec(10, unit="opencv hue", lo=0, hi=180)
    ripe_hue_min: int = spec(160, unit="opencv hue", lo=0, hi=180)
    unripe_hue_min: int = spec(30, unit="opencv hue", lo=0, hi=180)
    unripe_hue_max: int = spec(90, unit="opencv hue", lo=0, hi=180)
    min_saturation: int = spec(70, lo=0, hi=255)
    min_value: int = spec(40, lo=0, hi=255)
    min_depth: float = spec(0.1, unit="m", lo=0.0, hi=10.0, help="nearer readings are invalid")
    max_depth: float = spec(2.0, unit="m", lo=0.0, hi=20.0, help="farther readings are invalid")
    min_pixels: int = spec(15, lo=1, hi=100000, help="kept pixels needed to localise")
    min_fraction: float = spec(0.03, lo=0.0, hi=1.0, help="kept pixels / box area needed")
    centre_behind_surface: float = spec(1 / 3, lo=0.0, hi=1.0, help="x length, see module doc")

    def __post_init__(self) -> None:
        check_range(self)
        if self.unripe_hue_min > self.unripe_hue_max:
            raise ValueError(
                f"LocalisationConfig: unripe_hue_min {self.unripe_hue_min} > "
                f"unripe_hue_max {self.unripe_hue_max}"
            )
        if self.min_depth >= self.max_depth:
            raise ValueError(
                f"LocalisationConfig: min_depth {self.min_depth} >= max_depth {self.max_depth}"
            )


@dataclass(frozen=True)
class Localisation:
    """Per-detection results, N rows in detection order.

    localised: (N,) bool. depth: (N,) mean depth of the kept pixels, metres (NaN if not
    localised). n_pixels: (N,) kept pixels. centre_camera / centre_arm: (N, 3) metres.
    size: (N, 3) length, width (= length), height, metres; axis-aligned in the arm frame.
    """

    localised: np.ndarray
    depth: np.ndarray
    n_pixels: np.ndarray
    centre_camera: np.ndarray
    centre_arm: np.ndarray
    size: np.ndarray


def pixel_ranges(boxes_xyxy: np.ndarray, width: int, height: int) -> np.ndarray:
    """(N, 4) continuous xyxy -> (N, 4) int [u0, v0, u1, v1): pixels whose centre is inside.

    Pixel (u, v) has its centre at (u + 0.5, v + 0.5) (the convention of Intrinsics).
    """
    b = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    r = np.ceil(b - 0.5).astype(np.int64)
    np.clip(r, 0, np.array([width, height, width, height]), out=r)
    np.maximum(r[:, 2:], r[:, :2], out=r[:, 2:])
    return r


def colour_mask(color_rgb: np.ndarray, ripe: bool, config: LocalisationConfig) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (H, W) bool, step 1: red pixels (ripe) or green ones (unripe)."""
    return _colour_mask_u8(color_rgb, ripe, config) > 0


def _colour_mask_u8(color_rgb: np.ndarray, ripe: bool, config: LocalisationConfig) -> np.ndarray:
    """:func:`colour_mask` as OpenCV's 0 / 255 uint8 mask."""
    hsv = cv2.cvtColor(np.ascontiguousarray(color_rgb), cv2.COLOR_RGB2HSV)
    s, v = config.min_saturation, config.min_value
    if ripe:
        return cv2.bitwise_or(
            cv2.inRange(hsv, (0, s, v), (config.ripe_hue_max, 255, 255)),
            cv2.inRange(hsv, (config.ripe_hue_min, s, v), (180, 255, 255)),
        )
    return cv2.inRange(hsv, (config.unripe_hue_min, s, v), (config.unripe_hue_max, 255, 255))


def gather_boxes(
    color: np.ndarray, depth: np.ndarray, r: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(H, W, 3) colour and (H, W) depth images and (N, 4) [u0, v0, u1, v1) -> the pixels of
    every box, row-major and concatenated: (M, 3) colours, (M,) depths, and (N,) pixel counts
    per box (boxes may overlap: shared pixels appear once per box).

    Slices, not fancy indexing, each copied once straight into its place in the strips (one
    Python loop over the boxes for both images)."""
    counts = (r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])
    ends = np.cumsum(counts).tolist()
    size = ends[-1] if ends else 0
    pixels = np.empty((size, 3), color.dtype)
    depths = np.empty(size, depth.dtype)
    start = 0
    for (u0, v0, u1, v1), end in zip(r.tolist(), ends, strict=True):
        pixels[start:end].reshape(v1 - v0, u1 - u0, 3)[...] = color[v0:v1, u0:u1]
        depths[start:end].reshape(v1 - v0, u1 - u0)[...] = depth[v0:v1, u0:u1]
        start = end
    return pixels, depths, counts


def _segment_sums(
    values: np.ndarray, counts: np.ndarray, dtype: type[np.generic] = np.float64
) -> np.ndarray:
    """float64 sums of consecutive segments of ``values`` of lengths ``counts`` (empty -> 0),
    accumulated in ``dtype``."""
    sums = np.zeros(len(counts))
    nonempty = counts > 0
    if nonempty.any():
        starts = (np.cumsum(counts) - counts)[nonempty]
        sums[nonempty] = np.add.reduceat(values, starts, dtype=dtype)
    return sums


def mean_depths(
    color_rgb: np.ndarray,
    depth_m: np.ndarray,
    boxes_xyxy: np.ndarray,
    ripe: np.ndarray,
    config: LocalisationConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps 1-3: (N,) mean depth (NaN when not localised), (N,) kept pixels, (N,) localised.

    color_rgb: (H, W, 3) uint8. depth_m: (H, W) metres. boxes_xyxy: (N, 4) pixels. ripe: (N,)
    bool (red mask for True, green for False).

    Only the pixels inside boxes are touched: per colour, the boxes' pixels are copied into one
    (1, M, 3) strip (and their depths into an (M,) one), converted to HSV and thresholded in one
    call each, and per-box sums are segment sums over the strip, so the cost grows with the
    berries' pixel area, not the frame.
    """
    n = len(boxes_xyxy)
    h, w = depth_m.shape
    count = np.zeros(n)
    total = np.zeros(n)
    r = pixel_ranges(boxes_xyxy, w, h)
    color, depth = np.asarray(color_rgb), np.asarray(depth_m)
    for colour in (True, False):
        rows = np.flatnonzero(ripe == colour)
        pixels, d, counts = gather_boxes(color, depth, r[rows])
        if len(d) == 0:
            continue  # no box of this colour has a pixel: none is localised
        # 0 / 255 masks in OpenCV throughout (one pass each): the colour step, then the
        # depth range (OpenCV's inRange is False for NaN and infinities, like the comparisons);
        # counts are integer segment sums (exact in uint32), and the mask zeroes the dropped
        # depths bit for bit as np.where(kept, d, 0.0) would, at a quarter of its cost
        kept = _colour_mask_u8(pixels.reshape(1, -1, 3), colour, config)
        in_range = cv2.inRange(d.reshape(1, -1), config.min_depth, config.max_depth)
        flags = cv2.bitwise_and(kept, in_range).reshape(-1)
        count[rows] = _segment_sums(flags, counts, np.uint32) / 255
        total[rows] = _segment_sums(cv2.bitwise_and(d, d, mask=flags).reshape(-1), counts)
    area = (r[:, 2] - r[:, 0]) * (r[:, 3] - r[:, 1])
    ok = (count >= config.min_pixels) & (count >= config.min_fraction * area) & (count > 0)
    mean = np.where(ok, total / np.maximum(count, 1.0), np.nan)
    return mean, count.astype(np.int64), ok


def localise(
    color_rgb: np.ndarray,
    depth_m: np.ndarray,
    boxes_xyxy: np.ndarray,
    ripe: np.ndarray,
    intrinsics: Intrinsics,
    camera_to_arm: np.ndarray,
    config: LocalisationConfig | None = None,
) -> Localisation:
    """3D boxes of N image boxes (steps 1-5 of the module doc), all arrays of N rows."""
    config = config or LocalisationConfig()
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    ripe = np.asarray(ripe, dtype=bool).reshape(-1)
    depth, n_pixels, ok = mean_depths(color_rgb, depth_m, boxes, ripe, config)
    # The centre plane lies k * length behind the surface and the length is measured at that
    # plane: z_c = z_s + k * (x2 - x1) / fx * z_c  ->  z_c = z_s / (1 - k * (x2 - x1) / fx).
    k = config.centre_behind_surface
    shrink = np.clip(1.0 - k * (boxes[:, 2] - boxes[:, 0]) / intrinsics.fx, 0.5, 1.0)
    z = np.where(ok, depth, 0.0) / shrink
    x1 = (boxes[:, 0] - intrinsics.cx) / intrinsics.fx * z
    x2 = (boxes[:, 2] - intrinsics.cx) / intrinsics.fx * z
    y1 = (boxes[:, 1] - intrinsics.cy) / intrinsics.fy * z
    y2 = (boxes[:, 3] - intrinsics.cy) / intrinsics.fy * z
    length, height = x2 - x1, y2 - y1
    centre_camera = np.stack([(x1 + x2) / 2, (y1 + y2) / 2, z], axis=1)
    centre_arm = transform_points(camera_to_arm, centre_camera)
    size = np.stack([length, length, height], axis=1)
    nan = ~ok
    centre_camera[nan] = np.nan
    centre_arm[nan] = np.nan
    size[nan] = np.nan
    return Localisation(ok, depth, n_pixels, centre_camera, centre_arm, size)
