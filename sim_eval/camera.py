"""The simulated D435: aligned colour + depth frames and image-space ground truth.

:class:`SimCamera` implements :class:`strawpick.runtime.hardware.Camera` on the ``d435``
camera of the world: 640x480 colour with the D435's colour field of view (69 x 42 deg, so
fx != fy; MuJoCo renders the non-square pixels from ``focalpixel``), depth in metres along the
optical axis aligned to colour, with noise sigma = depth_noise * z^2 and holes at depth jumps
and on dark surfaces. :func:`berry_boxes` gives each berry's exact visible box from the
segmentation render, its projected (amodal) box and its occlusion ratio.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import mujoco
import numpy as np

from strawpick.geometry import Intrinsics, invert_transform, project_points
from strawpick.runtime.calibration import save_extrinsic
from strawpick.sim_eval.gl import gl_context
from strawpick.sim_eval.rig import CameraConfig
from strawpick.types import RGBDFrame

if TYPE_CHECKING:
    from strawpick.sim_eval.world import World

CAMERA_NAME = "d435"


class _Offscreen:
    """One offscreen GL context rendering colour and depth of a fixed camera in one pass."""

    def __init__(self, model: mujoco.MjModel, camera: int, width: int, height: int) -> None:
        self.model = model
        self._gl = gl_context(width, height)
        self._gl.make_current()
        self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150)
        mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN, self._ctx)
        self._ctx.readDepthMap = mujoco.mjtDepthMap.mjDEPTH_ZEROFAR
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self.scene = mujoco.MjvScene(model, maxgeom=4000)
        self._opt, self._pert = mujoco.MjvOption(), mujoco.MjvPerturb()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        self._cam.fixedcamid = camera
        self._rgb = np.empty((height, width, 3), np.uint8)
        self._depth = np.empty((height, width), np.float32)

    def render(self, data: mujoco.MjData, segment: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(H, W, 3) uint8 colour (segment: id colours) and (H, W) float32 z-depth [m]."""
        self._gl.make_current()
        cat = int(mujoco.mjtCatBit.mjCAT_ALL)
        mujoco.mjv_updateScene(self.model, data, self._opt, self._pert, self._cam, cat, self.scene)
        self.scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = segment
        self.scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = segment
        mujoco.mjr_render(self._rect, self.scene, self._ctx)
        mujoco.mjr_readPixels(self._rgb, self._depth, self._rect, self._ctx)
        extent = self.model.stat.extent
        near = np.float32(self.model.vis.map.znear * extent)
        far = np.float32(self.model.vis.map.zfar * extent)
        # undo the reversed-z perspective mapping (as mujoco.Renderer does)
        c = np.float32(-0.5) * (-(far + near) / (far - near)) - np.float32(0.5)
        d = np.float32(-0.5) * (-(np.float32(2) * far * near) / (far - near))
        depth = (d / (self._depth.astype(np.float64) + c)).astype(np.float32)
        return np.flipud(self._rgb).copy(), np.flipud(depth).copy()

    def segmentation(self, data: mujoco.MjData) -> np.ndarray:
        """(H, W) int32 geom id per pixel, -1 where no geom is seen."""
        rgb, _ = self.render(data, segment=True)
        code = rgb[..., 0].astype(np.int64) + (rgb[..., 1].astype(np.int64) << 8)
        code += rgb[..., 2].astype(np.int64) << 16
        lut = np.full(self.scene.ngeom + 2, -1, np.int32)
        for g in self.scene.geoms[: self.scene.ngeom]:
            if g.segid != -1 and g.objtype == int(mujoco.mjtObj.mjOBJ_GEOM):
                lut[g.segid + 1] = g.objid
        return lut[np.clip(code, 0, len(lut) - 1)]

    def close(self) -> None:
        self._ctx.free()
        self._gl.free()


class SimCamera:
    """Renders the world from the ``d435`` camera (implements the runtime's Camera); ``index``
    k > 0 renders the world's k-th extra camera (``WorldConfig.extra_cameras[k - 1]``)."""

    def __init__(
        self, world: World, rng: np.random.Generator | None = None, index: int = 0
    ) -> None:
        from strawpick.sim_eval.mjcf import camera_name

        self.world = world
        self.cfg = world.cfg.camera if index == 0 else world.cfg.extra_cameras[index - 1]
        self._rng = rng or np.random.default_rng(0)
        self._intr = self.cfg.intrinsics
        camera = world.model.camera(camera_name(index)).id
        self._gl = _Offscreen(world.model, camera, self._intr.width, self._intr.height)

    @property
    def intrinsics(self) -> Intrinsics:
        return self._intr

    @property
    def camera_to_arm(self) -> np.ndarray:
        """(4, 4) optical frame -> arm frame, the extrinsic calibration."""
        return self.cfg.camera_to_arm

    def save_calibration(self, path: str | Path) -> Path:
        """Write the camera -> arm extrinsic as the YAML file the runtime loads."""
        return save_extrinsic(self.camera_to_arm, path)

    def render(self) -> tuple[np.ndarray, np.ndarray]:
        """Noise-free (H, W, 3) uint8 RGB and (H, W) float32 depth [m] along the optical axis."""
        return self._gl.render(self.world.data)

    def render_segmentation(self) -> np.ndarray:
        """(H, W) int32 geom id per pixel, -1 where no geom is seen."""
        return self._gl.segmentation(self.world.data)

    def grab(self) -> RGBDFrame:
        color, depth = self.render()
        depth = sensor_depth(depth, color, self.cfg, self._rng)
        return RGBDFrame(color, depth, self.world.time, self._intr)

    def close(self) -> None:
        self._gl.close()


def sensor_depth(
    depth: np.ndarray, color: np.ndarray, cfg: CameraConfig, rng: np.random.Generator
) -> np.ndarray:
    """Ideal depth (H, W) metres -> D435-like depth: noise sigma = depth_noise * z^2 (constant
    over noise_block x noise_block cells), holes (0) at depth jumps and on dark pixels, 0
    outside [min_depth, max_depth]."""
    z = np.asarray(depth, dtype=np.float32)
    # the stereo matcher's errors are correlated over a few pixels: draw the noise on a coarse
    # grid of noise_block-pixel cells (also 16x fewer draws) and repeat it per cell
    k = cfg.noise_block
    h, w = z.shape
    coarse = rng.standard_normal((-(-h // k), -(-w // k)), dtype=np.float32)
    out = np.repeat(np.repeat(coarse, k, axis=0), k, axis=1)[:h, :w]
    out *= cfg.depth_noise * z * z
    out += z
    jump = np.zeros(z.shape, bool)
    dx = np.abs(np.diff(z, axis=1)) > cfg.edge_jump
    dy = np.abs(np.diff(z, axis=0)) > cfg.edge_jump
    jump[:, 1:] |= dx
    jump[:, :-1] |= dx
    jump[1:, :] |= dy
    jump[:-1, :] |= dy
    dark = cv2.cvtColor(np.ascontiguousarray(color), cv2.COLOR_RGB2GRAY) < cfg.dark_level * 255
    # random draws only where a hole may appear (cheaper than a full-frame draw)
    for candidates, p in ((jump, cfg.edge_hole_p), (dark, cfg.dark_hole_p)):
        v, u = np.nonzero(candidates)
        drop = rng.random(len(v), dtype=np.float32) < p
        out[v[drop], u[drop]] = 0.0
    out[(z < cfg.min_depth) | (z > cfg.max_depth)] = 0.0
    return out


@dataclass(frozen=True)
class BerryView:
    """One berry in one image. visible_xyxy: (4,) box of its segmentation pixels (pixel edges,
    so a single pixel (u, v) is [u, v, u + 1, v + 1]) or None when no pixel shows;
    projected_xyxy: (4,) its projected outline's box clipped to the image (None when outside
    or behind the camera); occlusion: 1 - visible pixels / projected outline pixels."""

    berry: int
    cls: str
    visible_xyxy: np.ndarray | None
    projected_xyxy: np.ndarray | None
    visible_pixels: int
    occlusion: float


def world_to_camera(world: World) -> np.ndarray:
    """(4, 4) arm (world) frame -> optical frame."""
    return invert_transform(world.cfg.camera.camera_to_arm)


def projected_outline(world: World, berry: int, intr: Intrinsics) -> np.ndarray | None:
    """(K, 2) convex outline of the berry's projection, pixels; None when behind the camera."""
    pts = world.berry_vertices(berry) @ world_to_camera(world)[:3, :3].T
    pts += world_to_camera(world)[:3, 3]
    if np.any(pts[:, 2] <= 0.01):
        return None
    uv = project_points(pts, intr).astype(np.float32)
    return cv2.convexHull(uv).reshape(-1, 2)


def _mask_box(mask: np.ndarray) -> np.ndarray | None:
    rows, cols = np.any(mask, axis=1), np.any(mask, axis=0)
    if not rows.any():
        return None
    y = np.nonzero(rows)[0]
    x = np.nonzero(cols)[0]
    return np.array([x[0], y[0], x[-1] + 1, y[-1] + 1], dtype=np.float64)


def berry_mask(world: World, seg: np.ndarray, berry: int) -> np.ndarray:
    """(H, W) bool: pixels where ``berry``'s fruit is seen (calyx excluded)."""
    return seg == world.model.geom(f"berry{berry}_fruit").id


def berry_views(world: World, seg: np.ndarray, intr: Intrinsics) -> list[BerryView]:
    """Image-space ground truth of every berry from a segmentation render ``seg`` (H, W)."""
    views = []
    for b in world.berry_ids:
        mask = berry_mask(world, seg, b)
        visible = int(mask.sum())
        outline = projected_outline(world, b, intr)
        projected, area = None, 0
        if outline is not None:
            fill = np.zeros(seg.shape, np.uint8)
            cv2.fillConvexPoly(
                fill, np.round(outline * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4
            )
            area = int(fill.sum())
            lo = np.clip(outline.min(axis=0), 0, [intr.width, intr.height])
            hi = np.clip(outline.max(axis=0), 0, [intr.width, intr.height])
            if np.all(hi > lo):
                projected = np.concatenate([lo, hi]).astype(np.float64)
        occlusion = 1.0 - visible / area if area > 0 else 1.0
        views.append(
            BerryView(
                b,
                world.berry_class(b),
                _mask_box(mask),
                projected,
                visible,
                float(np.clip(occlusion, 0.0, 1.0)),
            )
        )
    return views
