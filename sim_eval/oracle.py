"""Oracle perception: a PerceptionSource made from the simulator's ground truth.

It replaces the camera + detector + tracker + localisation chain with ground-truth 3D boxes that
pass through a configurable error model (:class:`~strawpick.sim_eval.suites.OracleConfig`), so
that the picking methods can be compared without a trained detector, and so that each error
source (noise, misses, occlusion, latency, calibration) can be switched on alone.

Per snapshot:

1. the ground truth is read at grab time; the clock then advances by ``latency`` (the loop's
   processing time), so the controller acts on a view that old, as on the robot. With
   ``charge_latency=False`` the snapshot returns at once and the caller charges the latency
   (the evaluation's :class:`~strawpick.runtime.control.stream.LatencyStream`, which lets
   the arm move while the look runs);
2. each berry's true box is moved into the camera frame with the true extrinsic and projected
   (pinhole) to an image box; berries outside the image or inside the gripper are not seen;
3. its visible fraction is estimated from the image ellipses of the berries in front of it
   (a 9 x 9 sample grid); the detector misses it with probability
   ``miss_rate + occlusion_miss (1 - visible)`` and always below ``min_visible``;
4. its centre gets Gaussian noise in the camera frame (depth noise growing with distance
   squared), and an occluded berry's depth is pulled towards the occluder's;
5. the noisy camera-frame box goes back to the arm frame with the *believed* extrinsic, which
   differs from the true one by the episode's calibration error;
6. the gripper (``occluders``: spheres along its body) hides what it covers in the image, as
   berries do, and shades it: the LED panel sits beside the camera, so the gripper's shadow
   falls on about what it covers. A ripe berry is read as unripe with probability
   ``class_flip + shadow_flip x shaded fraction`` (the paper's Table 2, failure 6b: a target
   "changed to unripe when gripper was approaching because of ... shadow");
7. identities: ripe berries carry a track id, at first their ground-truth id; when two ripe
   berries begin to overlap in the image (box IoU >= ``switch_iou`` in this look and not in the
   previous one) their ids are swapped with probability ``id_switch`` (a tracker's identity
   switch when two berries cross), so the "target" may become another berry.

With more cameras (``extra_views``), steps 2-4 and 6 run in every view with its own
extrinsic, intrinsics and random stream: a berry is missed only when every view misses it
(hidden, outside, below ``min_visible`` or the miss draw, each view's own occlusion). A berry
seen is reported from the view that sees the most of it (its noise, occlusion bias and
believed extrinsic; each view's extrinsic has its own calibration error), its image box that
of the first camera (the model loop's convention, :mod:`strawpick.runtime.perception`), and
its shadow read from the first camera's view, beside which the LED panel sits. The first view
draws from ``rng`` exactly as one camera does.

The target keeps its last known position with ``target_stale`` when it is not seen, as the real
loop does.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from strawpick.geometry import Intrinsics
from strawpick.runtime.hardware import Clock
from strawpick.sim_eval.suites import OracleConfig
from strawpick.types import Berry3D, Box3D, Snapshot


@dataclass(frozen=True)
class TrueBerry:
    """One berry as the simulator knows it: arm-frame box, class, hidden inside the gripper."""

    id: int
    cls: str
    box: Box3D
    hidden: bool = False


TruthFn = Callable[[], Sequence[TrueBerry]]


def perturbed_extrinsic(
    camera_to_arm: np.ndarray, rng: np.random.Generator, trans_std: float, rot_std: float
) -> np.ndarray:
    """(4, 4) the true camera -> arm transform with a small random rigid error applied."""
    axis = rng.normal(size=3)
    axis /= max(float(np.linalg.norm(axis)), 1e-12)
    angle = rng.normal(0.0, rot_std) if rot_std > 0 else 0.0
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    rot = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    delta = np.eye(4)
    delta[:3, :3] = rot
    delta[:3, 3] = rng.normal(0.0, trans_std, size=3) if trans_std > 0 else 0.0
    return delta @ np.asarray(camera_to_arm, dtype=np.float64)


def _corners(box: Box3D) -> np.ndarray:
    """(8, 3) the corners of an axis-aligned box."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    return box.center + signs * box.size / 2


def _project(points_cam: np.ndarray, intr: Intrinsics) -> np.ndarray:
    z = np.maximum(points_cam[:, 2], 1e-6)
    return np.stack(
        [points_cam[:, 0] / z * intr.fx + intr.cx, points_cam[:, 1] / z * intr.fy + intr.cy], 1
    )


def image_boxes(
    berries: Sequence[TrueBerry], arm_to_camera: np.ndarray, intr: Intrinsics
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project boxes: (N, 4) xyxy pixels (unclipped), (N,) centre depth [m], (N, 3) camera
    centres."""
    boxes = np.zeros((len(berries), 4))
    centres = np.zeros((len(berries), 3))
    for i, b in enumerate(berries):
        pts = _corners(b.box) @ arm_to_camera[:3, :3].T + arm_to_camera[:3, 3]
        uv = _project(pts, intr)
        boxes[i] = [uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()]
        centres[i] = arm_to_camera[:3, :3] @ b.box.center + arm_to_camera[:3, 3]
    return boxes, centres[:, 2].copy(), centres


def visible_fractions(
    boxes_xyxy: np.ndarray, depth: np.ndarray, intr: Intrinsics, grid: int = 9
) -> tuple[np.ndarray, np.ndarray]:
    """(N,) the visible fraction of each berry's image ellipse (in the image, not covered by a
    nearer berry's ellipse) and (N,) the depth of its main occluder (its own depth if none)."""
    n = len(boxes_xyxy)
    vis = np.ones(n)
    occ_depth = depth.copy()
    s = (np.arange(grid) + 0.5) / grid * 2 - 1
    gx, gy = np.meshgrid(s, s)
    inside = gx**2 + gy**2 <= 1.0
    ux, uy = gx[inside], gy[inside]
    cx, cy = (boxes_xyxy[:, 0] + boxes_xyxy[:, 2]) / 2, (boxes_xyxy[:, 1] + boxes_xyxy[:, 3]) / 2
    hx = np.maximum((boxes_xyxy[:, 2] - boxes_xyxy[:, 0]) / 2, 1e-6)
    hy = np.maximum((boxes_xyxy[:, 3] - boxes_xyxy[:, 1]) / 2, 1e-6)
    for i in range(n):
        px, py = cx[i] + ux * hx[i], cy[i] + uy * hy[i]
        seen = (px >= 0) & (px < intr.width) & (py >= 0) & (py < intr.height)
        best, best_cover = -1, 0
        for j in range(n):
            if j == i or depth[j] >= depth[i]:
                continue
            cover = ((px - cx[j]) / hx[j]) ** 2 + ((py - cy[j]) / hy[j]) ** 2 <= 1.0
            if cover.any():
                if cover.sum() > best_cover:
                    best, best_cover = j, int(cover.sum())
                seen &= ~cover
        vis[i] = seen.mean()
        if best >= 0:
            occ_depth[i] = depth[best]
    return vis, occ_depth


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two xyxy boxes."""
    w = min(a[2], b[2]) - max(a[0], b[0])
    h = min(a[3], b[3]) - max(a[1], b[1])
    if w <= 0 or h <= 0:
        return 0.0
    inter = w * h
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return float(inter / union) if union > 0 else 0.0


def covered_fractions(
    boxes_xyxy: np.ndarray,
    depth: np.ndarray,
    discs: np.ndarray,
    disc_depth: np.ndarray,
    grid: int = 9,
) -> np.ndarray:
    """(N,) the fraction of each berry's image ellipse covered by nearer image discs
    (``discs``: (M, 3) centre u, v and radius [px]; ``disc_depth``: (M,) [m])."""
    n = len(boxes_xyxy)
    out = np.zeros(n)
    if n == 0 or len(discs) == 0:
        return out
    s = (np.arange(grid) + 0.5) / grid * 2 - 1
    gx, gy = np.meshgrid(s, s)
    inside = gx**2 + gy**2 <= 1.0
    ux, uy = gx[inside], gy[inside]
    for i in range(n):
        x0, y0, x1, y1 = boxes_xyxy[i]
        px = (x0 + x1) / 2 + ux * max((x1 - x0) / 2, 1e-6)
        py = (y0 + y1) / 2 + uy * max((y1 - y0) / 2, 1e-6)
        cover = np.zeros(len(px), dtype=bool)
        for (u, v, r), z in zip(discs, disc_depth, strict=True):
            if 0 < z < depth[i]:
                cover |= (px - u) ** 2 + (py - v) ** 2 <= r * r
        out[i] = cover.mean()
    return out


#: () -> spheres (arm-frame centre (3,), radius [m]) that hide and shade the berries (the gripper)
OccludersFn = Callable[[], Sequence[tuple[np.ndarray, float]]]


class OraclePerception:
    """A :class:`~strawpick.runtime.hardware.PerceptionSource` over simulator ground truth.

    truth: returns the berries now (arm frame). camera_to_arm: the true (4, 4) extrinsic.
    charge_latency: sleep ``cfg.latency`` on the clock in every snapshot (a blocking look);
    False when a stream charges it. Either way the snapshot reports it in ``latency_s``.
    occluders: the gripper's spheres now (step 6 of the module docstring); None: nothing but
    berries hides a berry.
    """

    def __init__(
        self,
        truth: TruthFn,
        clock: Clock,
        camera_to_arm: np.ndarray,
        intrinsics: Intrinsics,
        cfg: OracleConfig,
        rng: np.random.Generator,
        charge_latency: bool = True,
        occluders: OccludersFn | None = None,
        extra_views: Sequence[tuple[np.ndarray, Intrinsics]] = (),
    ) -> None:
        self._truth, self._clock, self._cfg, self._rng = truth, clock, cfg, rng
        self._charge, self._occluders = charge_latency, occluders
        self._intr = intrinsics
        self._true_c2a = np.asarray(camera_to_arm, dtype=np.float64)
        self._arm_to_cam = np.linalg.inv(self._true_c2a)
        self.believed_camera_to_arm = perturbed_extrinsic(
            self._true_c2a, rng, cfg.calibration_error, cfg.calibration_rot
        )
        self._target: int | None = None
        self._last_target: Berry3D | None = None
        # identities (step 7): berry id -> track id; a stream of its own, drawn only when
        # switches are on, so the other errors' draws stay as they were
        self._ids: dict[int, int] = {}
        self._overlapping: set[tuple[int, int]] = set()
        self._switch_rng = (
            np.random.default_rng(int(rng.integers(2**31))) if cfg.id_switch > 0 else None
        )
        self.switches = 0  # identity switches so far
        # the other cameras: (true camera -> arm, arm -> camera, intrinsics, believed
        # extrinsic, own random stream); spawned streams leave ``rng``'s draws as they are
        self._views: list[
            tuple[np.ndarray, np.ndarray, Intrinsics, np.ndarray, np.random.Generator]
        ] = []
        for (c2a, intr), view_rng in zip(extra_views, rng.spawn(len(extra_views)), strict=True):
            c2a = np.asarray(c2a, dtype=np.float64)
            believed = perturbed_extrinsic(
                c2a, view_rng, cfg.calibration_error, cfg.calibration_rot
            )
            self._views.append((c2a, np.linalg.inv(c2a), intr, believed, view_rng))

    @property
    def calibration_error(self) -> float:
        """Metres the believed extrinsic moves a point 0.3 m in front of the camera."""
        p = np.array([0.0, 0.0, 0.3, 1.0])
        return float(np.linalg.norm((self.believed_camera_to_arm - self._true_c2a) @ p))

    def set_target(self, track_id: int | None) -> None:
        if track_id != self._target:
            self._last_target = None
        self._target = track_id

    def snapshot(self) -> Snapshot:
        t_grab = self._clock.now()
        truth = list(self._truth())
        berries = self._observe(truth)
        if self._charge and self._cfg.latency > 0:
            self._clock.sleep(self._cfg.latency)
        target = next((b for b in berries if b.track_id == self._target), None)
        stale = False
        if target is None and self._target is not None and self._last_target is not None:
            target, stale = self._last_target, True
        elif target is not None:
            self._last_target = target
        obstacles = tuple(b for b in berries if not (target is not None and b is target))
        return Snapshot(
            timestamp=t_grab,
            berries=tuple(berries),
            target=target,
            target_stale=stale,
            obstacles=obstacles,
            latency_s=MappingProxyType({"oracle": self._cfg.latency}),
        )

    def _observe(self, truth: list[TrueBerry]) -> list[Berry3D]:
        cfg, rng, intr = self._cfg, self._rng, self._intr
        if not truth:
            return []
        if self._views:
            return self._observe_views(truth)
        boxes, depth, centres = image_boxes(truth, self._arm_to_cam, intr)
        vis, occ_depth = visible_fractions(boxes, depth, intr)
        shade = self._shade(boxes, depth)
        vis = vis * (1.0 - shade)  # what the gripper covers is hidden too
        out = []
        for i, b in enumerate(truth):
            # one draw per berry per look whatever happens, so the stream stays aligned
            u, noise, size_n, flip = (
                rng.random(),
                rng.normal(size=3),
                rng.normal(size=3),
                rng.random(),
            )
            if b.hidden or depth[i] <= 0.02 or vis[i] < cfg.min_visible:
                continue
            if u < cfg.miss_rate + cfg.occlusion_miss * (1.0 - vis[i]):
                continue
            out.append(
                self._seen(
                    b,
                    centres[i],
                    float(depth[i]),
                    float(vis[i]),
                    float(occ_depth[i]),
                    self.believed_camera_to_arm,
                    (noise, size_n, flip),
                    float(shade[i]),
                    boxes[i],
                )
            )
        return self._identities(out)

    def _seen(
        self,
        b: TrueBerry,
        centre: np.ndarray,
        depth: float,
        vis: float,
        occ_depth: float,
        believed: np.ndarray,
        draws: tuple[np.ndarray, np.ndarray, float],
        shade: float,
        box: np.ndarray,
    ) -> Berry3D:
        """The berry ``b`` as one look reports it: its camera-frame ``centre`` [m] at ``depth``
        with the look's noise and occlusion bias (``vis``: its visible fraction, ``occ_depth``:
        its occluder's depth), in the arm frame through the ``believed`` extrinsic, its size
        noisy, its class flipped by chance or by the gripper's ``shade``; ``draws`` = (centre
        noise (3,), size noise (3,), class draw), ``box`` its image box."""
        cfg = self._cfg
        noise, size_n, flip = draws
        scale = (depth / 0.3) ** 2
        c = centre + noise * np.array(
            [cfg.position_noise, cfg.position_noise, cfg.depth_noise * scale]
        )
        c[2] -= cfg.occlusion_bias * (1.0 - vis) * max(0.0, depth - occ_depth)
        c_arm = believed[:3, :3] @ c + believed[:3, 3]
        size = np.abs(b.box.size * (1.0 + cfg.size_noise * size_n))
        size[1] = size[0]  # the paper's symmetry: width = length
        cls = b.cls
        if flip < cfg.class_flip:
            cls = "unripe" if cls == "ripe" else "ripe"
        elif cls == "ripe" and flip < cfg.class_flip + cfg.shadow_flip * shade:
            cls = "unripe"  # darkened by the gripper's shadow (the LED is by the first camera)
        return Berry3D(
            box=Box3D(c_arm, size),
            cls=cls,
            score=float(min(1.0, 0.7 + 0.3 * vis)),
            track_id=b.id if cls == "ripe" else None,
            box_xyxy=box.astype(np.float32),
        )

    def _observe_views(self, truth: list[TrueBerry]) -> list[Berry3D]:
        """:meth:`_observe` with several cameras (the module doc's multi-view rule)."""
        cfg = self._cfg
        views = [(self._arm_to_cam, self._intr, self.believed_camera_to_arm, self._rng)]
        views += [(a2c, intr, believed, r) for _, a2c, intr, believed, r in self._views]
        looks = []
        for a2c, intr, believed, _ in views:
            boxes, depth, centres = image_boxes(truth, a2c, intr)
            vis, occ_depth = visible_fractions(boxes, depth, intr)
            shade = self._shade(boxes, depth, a2c, intr)
            looks.append((boxes, depth, centres, vis * (1.0 - shade), occ_depth, shade, believed))
        n = len(truth)
        # per view, one draw per berry per look (the first view's as one camera draws them)
        draws: list[list[tuple[Any, ...]]] = []
        for v, (_, _, _, r) in enumerate(views):
            if v == 0:
                draws.append(
                    [(r.random(), r.normal(size=3), r.normal(size=3), r.random()) for _ in range(n)]
                )
            else:
                draws.append([(r.random(), r.normal(size=3), None, None) for _ in range(n)])
        out = []
        for i, b in enumerate(truth):
            best, best_vis = -1, -1.0
            for v, (_, depth, _, vis, _, _, _) in enumerate(looks):
                if b.hidden or depth[i] <= 0.02 or vis[i] < cfg.min_visible:
                    continue
                if draws[v][i][0] < cfg.miss_rate + cfg.occlusion_miss * (1.0 - vis[i]):
                    continue
                if vis[i] > best_vis:
                    best, best_vis = v, float(vis[i])
            if best < 0:
                continue  # missed in every view
            _, depth, centres, vis, occ_depth, _, believed = looks[best]
            _, _, size_n, flip = draws[0][i]
            out.append(
                self._seen(
                    b,
                    centres[i],
                    float(depth[i]),
                    float(vis[i]),
                    float(occ_depth[i]),
                    believed,
                    (draws[best][i][1], size_n, flip),
                    float(looks[0][5][i]),
                    looks[0][0][i],
                )
            )
        return self._identities(out)

    def _shade(
        self,
        boxes: np.ndarray,
        depth: np.ndarray,
        arm_to_cam: np.ndarray | None = None,
        intrinsics: Intrinsics | None = None,
    ) -> np.ndarray:
        """(N,) the fraction of each berry covered (and shaded) by the gripper's spheres, in
        the first camera or the one ``arm_to_cam`` and ``intrinsics`` give."""
        if self._occluders is None:
            return np.zeros(len(boxes))
        spheres = list(self._occluders())
        if not spheres:
            return np.zeros(len(boxes))
        a2c = self._arm_to_cam if arm_to_cam is None else arm_to_cam
        intr = self._intr if intrinsics is None else intrinsics
        cam = np.array([a2c[:3, :3] @ np.asarray(c) + a2c[:3, 3] for c, _ in spheres])
        z = np.maximum(cam[:, 2], 1e-6)
        discs = np.stack(
            [
                cam[:, 0] / z * intr.fx + intr.cx,
                cam[:, 1] / z * intr.fy + intr.cy,
                np.array([r for _, r in spheres]) / z * intr.fx,
            ],
            1,
        )
        return covered_fractions(boxes, depth, discs, cam[:, 2])

    def _identities(self, seen: list[Berry3D]) -> list[Berry3D]:
        """Apply step 7: swap the ids of ripe berries that have begun to overlap, then report
        every ripe berry under its current track id."""
        if self._switch_rng is None:
            return seen
        ripe = [b for b in seen if b.track_id is not None and b.box_xyxy is not None]
        now: set[tuple[int, int]] = set()
        for i, a in enumerate(ripe):
            for b in ripe[i + 1 :]:
                assert a.track_id is not None and b.track_id is not None
                assert a.box_xyxy is not None and b.box_xyxy is not None
                if _iou(a.box_xyxy, b.box_xyxy) >= self._cfg.switch_iou:
                    now.add((min(a.track_id, b.track_id), max(a.track_id, b.track_id)))
        for pair in sorted(now - self._overlapping):  # pairs that began to cross
            if self._switch_rng.random() < self._cfg.id_switch:
                p, q = pair
                self._ids[p], self._ids[q] = self._ids.get(q, q), self._ids.get(p, p)
                self.switches += 1
        self._overlapping = now
        return [
            replace(b, track_id=self._ids.get(b.track_id, b.track_id))
            if b.track_id is not None
            else b
            for b in seen
        ]
