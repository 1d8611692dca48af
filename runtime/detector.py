"""The YOLOv4 detector on ONNX Runtime: image in, :class:`Detections` in image pixels out.

Everything about the model comes from its metadata (:mod:`strawpick.runtime.onnx_meta`): input
size, letterbox or plain resize, raw heads (decoded here in numpy) or decoded boxes, anchors,
NMS kind. The session is set up for a small robot computer: intra-op threads as configured
(one inter-op thread), full graph optimisation, and the TensorRT or CUDA provider first when
this onnxruntime build has them.

Preprocessing follows :mod:`strawpick.preprocess` (darknet's geometry, shared with the torch
detector). Its darknet-exact resize is written in numpy and takes ~90 ms for a 640x480 frame
on one core, more than the whole network; the runtime therefore does the same aligned-corner
bilinear resize with one ``cv2.warpAffine`` (~2 ms), which agrees with
``strawpick.preprocess.darknet_resize`` within 1e-4 (tests/runtime/test_detector.py checks
it); ``exact_preprocess=True`` uses the numpy path.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import onnxruntime as ort

from strawpick.config import check_range, spec
from strawpick.constants import DETECTION_CONFIDENCE, NMS_IOU, OBSTACLE_CONFIDENCE
from strawpick.errors import UsageError
from strawpick.preprocess import (
    LETTERBOX_FILL,
    LetterboxInfo,
    boxes_network_to_image,
    letterbox_geometry,
    preprocess,
)
from strawpick.runtime.class_roles import ClassRoles, ClassRolesError, class_roles
from strawpick.runtime.decode import decode_heads, select_detections
from strawpick.runtime.fp16 import upcast_fp16
from strawpick.runtime.graph_outputs import expose_outputs
from strawpick.runtime.onnx_meta import MetadataError, ModelMeta, read_meta
from strawpick.runtime.protocols import DetectedFrame
from strawpick.types import Detections

GRAPH_LEVELS = {
    "disable": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
    "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
    "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
    "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
}
GPU_PROVIDERS = ("TensorrtExecutionProvider", "CUDAExecutionProvider")


@dataclass(frozen=True)
class DetectorConfig:
    """conf_threshold: on objectness x class probability, the target class's (the paper's
    robot uses 0.7) and that of any class that is not an obstacle. obstacle_threshold: the
    obstacle classes' (``PickingConfig.obstacle_classes``, "unripe"), lower because an unseen
    obstacle is captured with the target while a false one only costs a push
    (:data:`strawpick.constants.OBSTACLE_CONFIDENCE`; :func:`class_thresholds` resolves both).
    providers: "auto" (TensorRT, CUDA when present, else CPU), "cpu", or a comma list.
    allow_spinning: ONNX Runtime's worker threads busy-wait after a run; off by default
    because on a robot computer the cores are shared (tracker, controller, camera), where
    spinning slowed yolov4-tiny from ~150 to ~220 ms median on this loaded 2-core machine.
    upcast_fp16_on_cpu: run an fp16 file in fp32 when only the CPU provider runs it
    (``runtime/fp16.py``)."""

    conf_threshold: float = spec(DETECTION_CONFIDENCE, lo=0.0, hi=1.0, help="target class")
    obstacle_threshold: float = spec(OBSTACLE_CONFIDENCE, lo=0.0, hi=1.0, help="obstacles")
    iou_threshold: float = spec(NMS_IOU, lo=0.0, hi=1.0)
    max_detections: int = spec(100, lo=1, hi=10000)
    intra_op_threads: int = spec(2, lo=0, hi=256, help="0 = onnxruntime's default")
    graph_optimization: Literal["disable", "basic", "extended", "all"] = "all"
    providers: str = "auto"
    exact_preprocess: bool = False
    allow_spinning: bool = False
    upcast_fp16_on_cpu: bool = True

    def __post_init__(self) -> None:
        check_range(self)


def class_thresholds(
    config: DetectorConfig, names: Sequence[str], roles: ClassRoles | None = None
) -> np.ndarray:
    """(C,) float32: the score threshold of each class of a model whose class names are
    ``names``: ``obstacle_threshold`` for the obstacles of ``roles``, ``conf_threshold`` for
    the target. Without ``roles``, those of the default names
    (:func:`~strawpick.runtime.class_roles.class_roles`: "ripe" the target, "unripe" an
    obstacle); a model whose names these cannot map (a class that is neither) has every class
    at ``conf_threshold``."""
    out = np.full(len(names), config.conf_threshold, np.float32)
    if roles is None:
        try:
            roles = class_roles(names)
        except ClassRolesError:
            return out
    if roles.names != tuple(names):
        raise ClassRolesError(f"class roles for {roles.names} given with classes {tuple(names)}")
    out[list(roles.obstacles)] = config.obstacle_threshold
    return out


def describe_thresholds(names: Sequence[str], thresholds: Sequence[float] | np.ndarray) -> str:
    """One line: ``thresholds: 'ripe' 0.7, 'unripe' 0.4``."""
    pairs = ", ".join(f"{n!r} {float(t):.3g}" for n, t in zip(names, thresholds, strict=True))
    return f"thresholds: {pairs}"


def choose_providers(request: str) -> list[str]:
    """Execution providers for a request ("auto", "cpu", or "A,B"), best first."""
    available = ort.get_available_providers()
    if request == "auto":
        return [p for p in GPU_PROVIDERS if p in available] + ["CPUExecutionProvider"]
    if request == "cpu":
        return ["CPUExecutionProvider"]
    names = [p.strip() for p in request.split(",") if p.strip()]
    missing = [p for p in names if p not in available]
    if missing:
        raise UsageError(f"DetectorConfig.providers: {missing} not in this onnxruntime {available}")
    return names


def make_session(
    path: str | Path,
    threads: int,
    graph: str,
    providers: str,
    spinning: bool = False,
    upcast_fp16_on_cpu: bool = True,
    extra_outputs: Sequence[str] = (),
) -> ort.InferenceSession:
    """An InferenceSession with the runtime's thread and optimisation settings.

    On the CPU provider alone an fp16 model runs in fp32 (``runtime/fp16.py``: ONNX Runtime's
    CPU fp16 path is slower), unless ``upcast_fp16_on_cpu`` is False. ``extra_outputs`` names
    intermediate tensors returned after the model's own outputs (``runtime/graph_outputs.py``).
    """
    options = ort.SessionOptions()
    options.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    options.intra_op_num_threads = threads
    options.inter_op_num_threads = 1
    options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    options.graph_optimization_level = GRAPH_LEVELS[graph]
    chosen = choose_providers(providers)
    model: str | bytes = str(path)
    if upcast_fp16_on_cpu and chosen == ["CPUExecutionProvider"]:
        model = upcast_fp16(path) or model
    if extra_outputs:
        model = expose_outputs(model, extra_outputs)
    return ort.InferenceSession(model, options, providers=chosen)


def open_model(
    path: str | Path, kind: str, what: str, threads: int, graph: str, providers: str
) -> tuple[ort.InferenceSession, ModelMeta]:
    """A session on ``path`` (:func:`make_session`) and its metadata, refused with
    MetadataError unless the metadata's kind is ``kind`` (``what`` names it in the message)."""
    session = make_session(path, threads, graph, providers)
    meta = read_meta(session)
    if meta.kind != kind:
        raise MetadataError(f"{path}: a {meta.kind} model, not {what}")
    return session, meta


def fast_preprocess(image_rgb: np.ndarray, info: LetterboxInfo) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (3, net_h, net_w) float32 in [0, 1], darknet's aligned-corner
    bilinear resize (and letterbox) through one cv2.warpAffine."""
    src = image_rgb.astype(np.float32)
    sx = (info.src_w - 1) / (info.new_w - 1) if info.new_w > 1 else 0.0
    sy = (info.src_h - 1) / (info.new_h - 1) if info.new_h > 1 else 0.0
    matrix = np.array([[sx, 0.0, 0.0], [0.0, sy, 0.0]])
    resized: np.ndarray = cv2.warpAffine(
        src,
        matrix,
        (info.new_w, info.new_h),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )
    resized = resized * np.float32(1.0 / 255.0)
    if info.letterbox:
        canvas = np.full((info.net_h, info.net_w, 3), LETTERBOX_FILL, np.float32)
        canvas[info.dy : info.dy + info.new_h, info.dx : info.dx + info.new_w] = resized
        resized = canvas
    return np.ascontiguousarray(resized.transpose(2, 0, 1))


class OnnxDetector:
    """A strawpick detector ONNX file on ONNX Runtime; implements the perception loop's
    :class:`~strawpick.runtime.protocols.FrameDetector`.

    :meth:`detect` returns the detections; :meth:`detect_frame` also returns the intermediate
    tensors it is asked for (an embedding head's feature map). ``extra_outputs`` names tensors
    the session returns from the start; a tensor asked for later is added to the session then
    (rebuilt once). ``roles`` says which classes are obstacles (their threshold is
    ``config.obstacle_threshold``); None reads them from the model's class names with the
    default target and obstacle names (:func:`class_thresholds`).
    """

    def __init__(
        self,
        path: str | Path,
        config: DetectorConfig | None = None,
        extra_outputs: Sequence[str] = (),
        roles: ClassRoles | None = None,
    ) -> None:
        self.path = Path(path)
        self.config = config or DetectorConfig()
        self._open(tuple(extra_outputs))
        self.meta: ModelMeta = read_meta(self.session)
        if self.meta.kind != "detector":
            raise MetadataError(f"{path}: a {self.meta.kind} model, not a detector")
        #: (C,) the score threshold of each class (:func:`class_thresholds`)
        self.thresholds = class_thresholds(self.config, self.meta.class_names, roles)
        self.input_name = self.session.get_inputs()[0].name
        #: seconds spent in the last detect_frames: "preprocess", "network", "postprocess"
        self.last_timing: dict[str, float] = {}

    def _open(self, extra_outputs: tuple[str, ...]) -> None:
        c = self.config
        self.session = make_session(
            self.path,
            c.intra_op_threads,
            c.graph_optimization,
            c.providers,
            c.allow_spinning,
            c.upcast_fp16_on_cpu,
            extra_outputs,
        )
        self.extra_outputs = extra_outputs
        self._n_own_outputs = len(self.session.get_outputs()) - len(extra_outputs)

    def add_outputs(self, names: Sequence[str]) -> None:
        """Also return the tensors ``names`` from every run (the session is rebuilt once, when
        one of them is new)."""
        wanted = self.extra_outputs + tuple(n for n in names if n not in self.extra_outputs)
        if wanted != self.extra_outputs:
            self._open(wanted)

    @property
    def class_names(self) -> tuple[str, ...]:
        return self.meta.class_names

    def prepare(self, image_rgb: np.ndarray) -> tuple[np.ndarray, LetterboxInfo]:
        """The network input (3, H, W) for one image and where the image went in it."""
        m = self.meta
        letterbox = m.resize == "letterbox"
        if self.config.exact_preprocess:
            pre = preprocess(image_rgb, m.input_width, m.input_height, letterbox)
            x, info = pre.tensor, pre.info
        else:
            h, w = image_rgb.shape[:2]
            info = letterbox_geometry(w, h, m.input_width, m.input_height, letterbox)
            x = fast_preprocess(image_rgb, info)
        if m.input_mean != (0.0, 0.0, 0.0) or m.input_std != (1.0, 1.0, 1.0):
            mean = np.asarray(m.input_mean, np.float32)[:, None, None]
            std = np.asarray(m.input_std, np.float32)[:, None, None]
            x = (x - mean) / std
        return x, info

    def run(self, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, 3, H, W) network inputs -> boxes (B, N, 4) xyxy input pixels, scores (B, N, C)."""
        return self._run(batch)[:2]

    def _run(self, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
        """:meth:`run` and the (B, ...) extra outputs, in ``extra_outputs`` order."""
        m = self.meta
        n = len(batch)
        if not m.dynamic_batch and n != m.batch_size:
            pad = np.zeros(((-n) % m.batch_size, *batch.shape[1:]))
            batch = np.concatenate([batch, pad.astype(np.float32)])
        outputs = []
        step = len(batch) if m.dynamic_batch else m.batch_size
        for start in range(0, len(batch), step):
            outputs.append(self.session.run(None, {self.input_name: batch[start : start + step]}))
        if len(outputs) == 1:  # one call (the loop's case): no copies
            tensors = [t[:n] for t in outputs[0]]
        else:
            tensors = [np.concatenate([o[k] for o in outputs])[:n] for k in range(len(outputs[0]))]
        heads, extra = tensors[: self._n_own_outputs], tensors[self._n_own_outputs :]
        if m.output == "raw":
            boxes, scores = decode_heads(heads, m.heads)
        else:
            boxes, scores = heads[0], heads[1]
        # Not clipped before NMS: darknet suppresses on the unclipped boxes and clips after.
        return boxes, scores, extra

    def detect_frames(
        self, images_rgb: Sequence[np.ndarray], maps: Sequence[str] = ()
    ) -> list[DetectedFrame]:
        """Each (H, W, 3) uint8 RGB image's detections (boxes in its pixels) with the
        intermediate tensors ``maps`` of its run."""
        if not images_rgb:
            return []
        self.add_outputs(maps)
        t0 = time.perf_counter()
        prepared = [self.prepare(im) for im in images_rgb]
        t1 = time.perf_counter()
        boxes, scores, extra = self._run(np.stack([p[0] for p in prepared]))
        t2 = time.perf_counter()
        named = dict(zip(self.extra_outputs, extra, strict=True))
        c, m = self.config, self.meta
        result = []
        for i, (_, info) in enumerate(prepared):
            kept_boxes, kept_scores, kept_classes = select_detections(
                boxes[i],
                scores[i],
                self.thresholds,
                c.iou_threshold,
                m.nms_kind,
                m.beta_nms,
                c.max_detections,
            )
            detections = Detections(
                boxes_network_to_image(kept_boxes, info).astype(np.float32),
                kept_scores,
                kept_classes,
            )
            result.append(DetectedFrame(detections, info, {k: named[k][i] for k in maps}))
        t3 = time.perf_counter()
        self.last_timing = {"preprocess": t1 - t0, "network": t2 - t1, "postprocess": t3 - t2}
        return result

    def detect_frame(self, color_rgb: np.ndarray, maps: Sequence[str] = ()) -> DetectedFrame:
        """(H, W, 3) uint8 RGB -> its detections with the intermediate tensors ``maps``."""
        return self.detect_frames([color_rgb], maps)[0]

    def detect_batch(self, images_rgb: Sequence[np.ndarray]) -> list[Detections]:
        """Detections for each (H, W, 3) uint8 RGB image, boxes in that image's pixels."""
        return [f.detections for f in self.detect_frames(images_rgb)]

    def detect(self, color_rgb: np.ndarray) -> Detections:
        """(H, W, 3) uint8 RGB -> Detections in its pixels."""
        return self.detect_frame(color_rgb).detections
