"""The perception loop: RGB-D frame -> detections -> tracks -> 3D boxes in the arm frame.

One call of :meth:`PerceptionLoop.snapshot` is one round of the paper's Fig. 3 loop: grab a frame
only now (the paper's loop grabs when the network starts a new round), detect, track the ripe
berries with Deep SORT (appearance features of all boxes of the frame in one batch), localise
every berry by colour thresholding and mean depth, and return a :class:`Snapshot` in the arm
frame with the time spent in each step.

With more cameras (``extra_views``: each a camera and its camera -> arm extrinsic), every round
grabs a frame of every view, detects and localises in each view with its own extrinsic, fuses
the views' berries in the arm frame (:mod:`strawpick.runtime.fusion`) and tracks the fused
berries with the one tracker, so a track id names a berry whichever view sees it. The tracker
works in the first camera's image: a fused berry that camera saw keeps its detection box there,
one only another view saw is tracked on its fused 3D box projected into the first camera's
image, and its appearance features are cut from the view that saw it (the first camera's
when it did). Only localised detections are fused, so a detection no view could localise (no
valid depth of its colour) is not tracked, where one camera's loop tracks it unlocalised.

The target is named by track id (:meth:`set_target`). While the tracker does not report it in a
frame, the snapshot carries its last known position with ``target_stale`` True, while the
obstacles keep updating; a detection lying where the stale target is (within
``target_merge_distance``) is taken for the target itself and not reported as an obstacle.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import cast

import numpy as np

from strawpick import CLASS_NAMES
from strawpick.config import check_range, spec
from strawpick.geometry import Intrinsics, invert_transform, project_points
from strawpick.runtime.class_roles import ClassRoles, ClassRolesError, class_roles
from strawpick.runtime.detector import DetectorConfig
from strawpick.runtime.fusion import Fused, FusionConfig, ViewBerries, fuse
from strawpick.runtime.hardware import Camera
from strawpick.runtime.localisation import Localisation, LocalisationConfig, localise
from strawpick.runtime.protocols import DetectedFrame, Detector, FeatureExtractor, FrameDetector
from strawpick.runtime.tracking.tracker import Tracker, TrackerConfig
from strawpick.types import Berry3D, Box3D, Detections, RGBDFrame, Snapshot


@dataclass(frozen=True)
class PerceptionConfig:
    """The loop's parameters (``perception.yaml`` of a bundle). ``detector`` configures the
    ONNX detector when the loop is built from model files (ignored for other detectors);
    descriptor_threads: ONNX Runtime intra-op threads of the appearance model. use_descriptor:
    False runs Deep SORT on motion and IoU only, even when a bundle has an appearance model.
    The class picked (tracked, "ripe") comes from the model's class names
    (:mod:`strawpick.runtime.class_roles`); ``ripe_class``, when set, must name the same index,
    and ``tracker.classes`` is that class (its default ``(0,)`` stands for it)."""

    detector: DetectorConfig = field(default_factory=DetectorConfig)
    descriptor_threads: int = spec(1, lo=0, hi=256)
    use_descriptor: bool = True
    localisation: LocalisationConfig = field(default_factory=LocalisationConfig)
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    ripe_class: int | None = spec(
        None, lo=0, help="None: from the class names; an index given must agree with them"
    )
    target_merge_distance: float = spec(0.015, unit="m", lo=0.0, hi=0.2)
    fusion: FusionConfig = field(default_factory=FusionConfig)  # with more than one camera

    def __post_init__(self) -> None:
        check_range(self)


@dataclass(frozen=True)
class ViewStep:
    """What one camera of several saw in a round: its frame, detections, localisation."""

    frame: RGBDFrame
    detections: Detections
    localisation: Localisation


@dataclass(frozen=True)
class PerceptionStep:
    """Everything one round saw, for annotation and logging.

    track_ids: (N,) int64 per detection, -1 where no confirmed track matched it. With several
    cameras, ``frame`` is the first camera's, ``detections`` / ``localisation`` / ``track_ids``
    are the fused berries' (their boxes in the first camera's image, see the module doc) and
    ``views`` holds each camera's own round (empty with one camera).
    """

    frame: RGBDFrame
    detections: Detections
    track_ids: np.ndarray
    localisation: Localisation
    snapshot: Snapshot
    views: tuple[ViewStep, ...] = ()


class PerceptionLoop:
    """Implements :class:`~strawpick.runtime.hardware.PerceptionSource` on a camera.

    The loop's tracker is ``config.tracker`` with ``appearance`` set by the descriptor (an
    explicit ``appearance: false`` with a descriptor is refused: ``use_descriptor`` is the
    switch). Given a descriptor, every frame's boxes are described; one that reads the
    detector's feature maps (:attr:`FeatureExtractor.maps`) gets them from the same detector
    run: the loop asks the detector's ``detect_frame`` for them and hands the frame over.
    None runs Deep SORT without appearance (the motion-only cascade on the Kalman gate, then
    IoU), which the paper notes also tracks, less well.
    """

    def __init__(
        self,
        camera: Camera,
        detector: Detector,
        camera_to_arm: np.ndarray,
        config: PerceptionConfig | None = None,
        descriptor: FeatureExtractor | None = None,
        class_names: tuple[str, ...] = CLASS_NAMES,
        roles: ClassRoles | None = None,
        extra_views: Sequence[tuple[Camera, np.ndarray]] = (),
    ) -> None:
        self.camera = camera
        self.detector = detector
        self.descriptor = descriptor
        #: the detector tensors the appearance model reads; asked of the detector every frame
        self.maps = descriptor.maps if descriptor is not None else ()
        self._frame_detector: FrameDetector | None = None
        if self.maps:
            if not callable(getattr(detector, "detect_frame", None)):
                raise TypeError(
                    f"PerceptionLoop: the appearance model reads the detector's maps "
                    f"{self.maps}; the detector {type(detector).__name__} has no detect_frame "
                    f"(runtime/protocols.py FrameDetector)"
                )
            self._frame_detector = cast(FrameDetector, detector)
        self.camera_to_arm = np.asarray(camera_to_arm, dtype=np.float64)
        if self.camera_to_arm.shape != (4, 4):
            raise ValueError(f"camera_to_arm: expected (4, 4), got {self.camera_to_arm.shape}")
        #: the other cameras and their extrinsics (camera 2, 3, ...); empty with one camera
        self.extra_views = tuple(
            (cam, np.asarray(c2a, dtype=np.float64)) for cam, c2a in extra_views
        )
        for k, (_, c2a) in enumerate(self.extra_views):
            if c2a.shape != (4, 4):
                raise ValueError(
                    f"extra_views[{k}] camera_to_arm: expected (4, 4), got {c2a.shape}"
                )
        self.config = config or PerceptionConfig()
        self.class_names = class_names
        if descriptor is not None and not self.config.tracker.appearance:
            raise ValueError(
                "PerceptionConfig.tracker.appearance is False but the loop was given an "
                "appearance model: leave appearance out (the loop sets it) and set "
                "use_descriptor: false to track without appearance"
            )
        self.roles = roles or class_roles(class_names)
        if self.roles.names != tuple(class_names):
            raise ClassRolesError(
                f"class roles for {self.roles.names} given with a model of classes {class_names}"
            )
        self.ripe_class = self.roles.target
        given = self.config.ripe_class
        if given is not None and given != self.ripe_class:
            raise ClassRolesError(
                f"PerceptionConfig.ripe_class = {given}, but the model's classes "
                f"{list(class_names)} make class {self.ripe_class} the target "
                f"({self.roles.describe()})"
            )
        tracked = self.config.tracker.classes
        if tracked not in ((0,), (self.ripe_class,)):
            raise ClassRolesError(
                f"PerceptionConfig.tracker.classes = {tracked}: the loop tracks the target class "
                f"only ({self.roles.describe()})"
            )
        # the tracker tracks on appearance exactly when the loop has an appearance model, and
        # the target class only
        self.tracker = Tracker(
            replace(
                self.config.tracker,
                appearance=descriptor is not None,
                classes=(self.ripe_class,),
            )
        )
        self.target_id: int | None = None
        self._last_target: Berry3D | None = None
        self.last: PerceptionStep | None = None

    def set_target(self, track_id: int | None) -> None:
        if track_id != self.target_id:
            self._last_target = None
        self.target_id = track_id

    def snapshot(self) -> Snapshot:
        return self.step().snapshot

    def step(self) -> PerceptionStep:
        """One round of the loop on a freshly grabbed frame.

        Latencies (seconds): grab, detect, describe, track, localise, after_detect (the last
        three together: what the steps after the detector cost the loop) and total.
        """
        if self.extra_views:
            return self._step_views()
        t0 = time.perf_counter()
        frame = self.camera.grab()
        t1 = time.perf_counter()
        detections, detected = self._detect(frame)
        t2 = time.perf_counter()
        rows = self._tracked_rows(detections)
        features = self._features(frame, detections, detected, rows)
        t3 = time.perf_counter()
        track_ids = self._track(detections, rows, features)
        t4 = time.perf_counter()
        loc = localise(
            frame.color,
            frame.depth,
            detections.boxes_xyxy,
            detections.classes == self.ripe_class,
            frame.intrinsics,
            self.camera_to_arm,
            self.config.localisation,
        )
        berries = self._berries(detections, track_ids, loc)
        t5 = time.perf_counter()
        latency = {"grab": t1 - t0, "detect": t2 - t1, "describe": t3 - t2, "track": t4 - t3}
        latency.update(localise=t5 - t4, after_detect=t5 - t2, total=t5 - t0)
        snapshot = self._snapshot(frame.timestamp, berries, latency)
        self.last = PerceptionStep(frame, detections, track_ids, loc, snapshot)
        return self.last

    def _track(
        self, detections: Detections, rows: np.ndarray, features: np.ndarray | None
    ) -> np.ndarray:
        """(N,) the track id of each detection, -1 where it has none. The tracker sees the
        tracked classes only (``rows``, the target class): the obstacles are localised
        untracked, by design, not dropped by the tracker as a mistake."""
        self.tracker.predict()
        track_ids = np.full(len(detections), -1, np.int64)
        for out in self.tracker.update(detections.select(rows), features):
            if out.detection_index >= 0:
                track_ids[rows[out.detection_index]] = out.track_id
        return track_ids

    def _detect(self, frame: RGBDFrame) -> tuple[Detections, DetectedFrame | None]:
        if self._frame_detector is not None:  # with the maps the appearance model reads
            detected = self._frame_detector.detect_frame(frame.color, self.maps)
            return detected.detections, detected
        return self.detector.detect(frame.color), None

    def _step_views(self) -> PerceptionStep:
        """:meth:`step` with several cameras: detect and localise per view, fuse, track."""
        cameras = [(self.camera, self.camera_to_arm), *self.extra_views]
        t0 = time.perf_counter()
        frames = [cam.grab() for cam, _ in cameras]
        t1 = time.perf_counter()
        detected = [self._detect(frame) for frame in frames]
        t2 = time.perf_counter()
        views = []
        for frame, (det, _), (_, c2a) in zip(frames, detected, cameras, strict=True):
            loc = localise(
                frame.color,
                frame.depth,
                det.boxes_xyxy,
                det.classes == self.ripe_class,
                frame.intrinsics,
                c2a,
                self.config.localisation,
            )
            views.append(ViewStep(frame, det, loc))
        fused = fuse([_view_berries(v) for v in views], self.config.fusion)
        arm_to_cam0 = invert_transform(self.camera_to_arm)
        boxes = np.zeros((len(fused), 4), np.float32)
        localised0 = np.flatnonzero(views[0].localisation.localised)
        for k, row in enumerate(fused.members[:, 0].tolist()):
            if row >= 0:  # the first camera saw it: its own box
                boxes[k] = views[0].detections.boxes_xyxy[localised0[row]]
            else:
                boxes[k] = _projected_box(
                    fused.centre[k], fused.size[k], arm_to_cam0, frames[0].intrinsics
                )
        detections = Detections(boxes, fused.score.astype(np.float32), fused.cls.copy())
        t3 = time.perf_counter()
        rows = self._tracked_rows(detections)
        features = self._view_features(views, detected, fused, rows, detections)
        t4 = time.perf_counter()
        track_ids = self._track(detections, rows, features)
        t5 = time.perf_counter()
        centre_cam0 = fused.centre @ arm_to_cam0[:3, :3].T + arm_to_cam0[:3, 3]
        n_pixels = np.zeros(len(fused), np.int64)
        for v, view in enumerate(views):
            kept = view.localisation.n_pixels[np.flatnonzero(view.localisation.localised)]
            seen = fused.members[:, v] >= 0
            n_pixels[seen] += kept[fused.members[seen, v]]
        loc = Localisation(
            np.ones(len(fused), bool),
            centre_cam0[:, 2].copy(),
            n_pixels,
            centre_cam0,
            fused.centre.copy(),
            fused.size.copy(),
        )
        berries = self._berries(detections, track_ids, loc)
        t6 = time.perf_counter()
        latency = {"grab": t1 - t0, "detect": t2 - t1, "describe": t4 - t3, "track": t5 - t4}
        latency.update(localise=(t3 - t2) + (t6 - t5), after_detect=t6 - t2, total=t6 - t0)
        snapshot = self._snapshot(frames[0].timestamp, berries, latency)
        self.last = PerceptionStep(frames[0], detections, track_ids, loc, snapshot, tuple(views))
        return self.last

    def _view_features(
        self,
        views: list[ViewStep],
        detected: list[tuple[Detections, DetectedFrame | None]],
        fused: Fused,
        rows: np.ndarray,
        detections: Detections,
    ) -> np.ndarray | None:
        """(len(rows), D) features of the tracked fused berries, each cut from the first view
        that saw it (zeros below the tracker's confidence, which it drops)."""
        if self.descriptor is None:
            return None
        features = np.zeros((len(rows), self.descriptor.feature_dim), np.float32)
        confident = detections.scores[rows] >= self.config.tracker.min_confidence
        seen = fused.members[rows] >= 0
        first = np.argmax(seen, axis=1)  # every fused berry has a view
        for v, view in enumerate(views):
            pick = np.flatnonzero(confident & (first == v))
            if len(pick) == 0:
                continue
            localised = np.flatnonzero(view.localisation.localised)
            det_rows = localised[fused.members[rows[pick], v]]
            boxes = view.detections.boxes_xyxy[det_rows]
            features[pick] = self.descriptor.features(view.frame.color, boxes, detected[v][1])
        return features

    def _tracked_rows(self, detections: Detections) -> np.ndarray:
        """Indices of the detections of the tracked classes, in detection order."""
        of_class = np.zeros(len(detections), bool)
        for cls in self.tracker.config.classes:  # a class or two: cheaper than np.isin
            of_class |= detections.classes == cls
        return np.flatnonzero(of_class)

    def _features(
        self,
        frame: RGBDFrame,
        detections: Detections,
        detected: DetectedFrame | None,
        rows: np.ndarray,
    ) -> np.ndarray | None:
        """(len(rows), D) features of the tracked ``rows``, or None without a descriptor (the
        tracker's motion-only cascade). Only the boxes the tracker keeps (confident enough) are
        described; the other rows are zeros, which the tracker drops with their detections."""
        if self.descriptor is None:
            return None
        features = np.zeros((len(rows), self.descriptor.feature_dim), np.float32)
        confident = detections.scores[rows] >= self.config.tracker.min_confidence
        if confident.any():
            boxes = detections.boxes_xyxy[rows[confident]]
            features[confident] = self.descriptor.features(frame.color, boxes, detected)
        return features

    def _berries(
        self, detections: Detections, track_ids: np.ndarray, loc: Localisation
    ) -> tuple[Berry3D, ...]:
        """The localised detections as berries, in detection order (their boxes validated all
        at once by :meth:`Box3D.from_rows`; scalars read as Python values in one go)."""
        rows = np.flatnonzero(loc.localised)
        boxes = Box3D.from_rows(loc.centre_arm[rows], loc.size[rows])
        ripe = (detections.classes[rows] == self.ripe_class).tolist()
        scores = detections.scores[rows].tolist()
        ids = track_ids[rows].tolist()
        image_boxes = detections.boxes_xyxy[rows].astype(np.float64)
        return tuple(
            Berry3D(box, "ripe" if r else "unripe", score, tid if tid >= 0 else None, image_box)
            for box, r, score, tid, image_box in zip(
                boxes, ripe, scores, ids, image_boxes, strict=True
            )
        )

    def _snapshot(
        self, timestamp: float, berries: tuple[Berry3D, ...], latency: dict[str, float]
    ) -> Snapshot:
        target = None
        if self.target_id is not None:
            target = next((b for b in berries if b.track_id == self.target_id), None)
        stale = False
        if target is not None:
            self._last_target = target
            obstacles = tuple(b for b in berries if b is not target)
        elif self._last_target is not None:
            target, stale = self._last_target, True
            near = self.config.target_merge_distance
            obstacles = tuple(
                b
                for b in berries
                if np.linalg.norm(b.box.center - target.box.center) > near or b.cls != target.cls
            )
        else:
            obstacles = berries
        return Snapshot(
            timestamp, berries, target, stale, obstacles, MappingProxyType(dict(latency))
        )


def _view_berries(view: ViewStep) -> ViewBerries:
    """One view's localised detections, for :func:`strawpick.runtime.fusion.fuse`."""
    loc, det = view.localisation, view.detections
    rows = np.flatnonzero(loc.localised)
    return ViewBerries(
        loc.centre_arm[rows],
        loc.size[rows],
        det.classes[rows].astype(np.int64),
        det.scores[rows].astype(np.float64),
        loc.n_pixels[rows].astype(np.float64),
    )


def _projected_box(
    centre: np.ndarray, size: np.ndarray, arm_to_camera: np.ndarray, intr: Intrinsics
) -> np.ndarray:
    """(4,) xyxy image box of an arm-frame axis-aligned box's 8 corners in a camera (points
    behind it clamped to 1 mm in front)."""
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    corners = centre + signs * size / 2
    cam = corners @ arm_to_camera[:3, :3].T + arm_to_camera[:3, 3]
    cam[:, 2] = np.maximum(cam[:, 2], 1e-3)
    uv = project_points(cam, intr)
    return np.array([uv[:, 0].min(), uv[:, 1].min(), uv[:, 0].max(), uv[:, 1].max()])
