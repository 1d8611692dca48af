"""Detection with the PyTorch network: images in, :class:`strawpick.types.Detections` out.

Steps, as darknet's detector does them: preprocessing (plain resize or letterbox, shared with
the ONNX runtime through :mod:`strawpick.preprocess`), the network, the [yolo] decode, the
score threshold on objectness x class probability (every class over the threshold is a
candidate, as in darknet), per-class NMS of the kind the last [yolo] layer names, and the
boxes mapped back to the original image's pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch

from strawpick.constants import DETECTION_CONFIDENCE, NMS_IOU
from strawpick.models.darknet import Darknet
from strawpick.models.nms import nms_per_class
from strawpick.models.yolo import decode
from strawpick.preprocess import LetterboxInfo, boxes_network_to_image, preprocess
from strawpick.types import Detections


@dataclass(frozen=True)
class DetectOptions:
    """conf: score threshold (objectness x class probability). class_conf: one threshold per
    class index in place of ``conf`` (the runtime's per-class thresholds), or None. iou: NMS
    threshold.
    letterbox: keep the aspect ratio with grey padding (else stretch, darknet's default).
    nms_kind: None for the last [yolo] layer's ``nms_kind``. size: the network input (width,
    height) in pixels, None for the cfg's ``[net]`` size."""

    conf: float = DETECTION_CONFIDENCE
    class_conf: tuple[float, ...] | None = None
    iou: float = NMS_IOU
    letterbox: bool = False
    nms_kind: str | None = None
    size: tuple[int, int] | None = None

    def __post_init__(self) -> None:
        for name in ("conf", "iou"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"DetectOptions.{name}: {value} outside [0, 1]")
        for value in self.class_conf or ():
            if not 0.0 <= value <= 1.0:  # NaN fails too
                raise ValueError(f"DetectOptions.class_conf: {value} outside [0, 1]")
        if self.size is not None and (
            len(self.size) != 2 or min(self.size) < 32 or any(v % 32 for v in self.size)
        ):
            raise ValueError(f"DetectOptions.size: {self.size} is not two multiples of 32")


def select(
    boxes: torch.Tensor,
    obj: torch.Tensor,
    cls: torch.Tensor,
    conf: float | Sequence[float],
    iou: float,
    kind: str,
    beta: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """One image's (N, 4) boxes, (N,) objectness, (N, C) class probabilities -> the kept
    (K, 4) boxes, (K,) scores and (K,) classes after the threshold (one, or (C,) one per
    class) and per-class NMS."""
    scores = obj[:, None] * cls  # (N, C)
    if isinstance(conf, float | int):
        over = scores > conf
    else:
        if len(conf) != scores.shape[-1]:
            raise ValueError(f"select: {len(conf)} thresholds for {scores.shape[-1]} classes")
        over = scores > torch.tensor(list(conf), dtype=scores.dtype, device=scores.device)
    candidate, klass = torch.nonzero(over, as_tuple=True)
    b, s = boxes[candidate], scores[candidate, klass]
    keep = nms_per_class(b, s, klass, iou, kind, beta)
    return b[keep], s[keep], klass[keep]


@torch.no_grad()
def detect(
    model: Darknet, images_rgb: Sequence[np.ndarray], options: DetectOptions | None = None
) -> list[Detections]:
    """Detections for each (H, W, 3) uint8 RGB image; boxes xyxy in that image's pixels."""
    options = options or DetectOptions()
    net_w, net_h = options.size or (model.net.width, model.net.height)
    prepared = [preprocess(im, net_w, net_h, options.letterbox) for im in images_rgb]
    if not prepared:
        return []
    device = next(model.parameters()).device
    x = torch.from_numpy(np.stack([p.tensor for p in prepared])).to(device)
    was_training = model.training
    model.eval()  # darknet's inference batch norm: the rolling statistics
    try:
        boxes, obj, cls = decode(model(x), model.heads, net_w, net_h)
    finally:
        model.train(was_training)
    last = model.heads[-1]
    kind = options.nms_kind or last.nms_kind
    conf = options.class_conf if options.class_conf is not None else options.conf
    return [
        _to_detections(
            select(boxes[i], obj[i], cls[i], conf, options.iou, kind, last.beta_nms),
            p.info,
        )
        for i, p in enumerate(prepared)
    ]


def _to_detections(
    kept: tuple[torch.Tensor, torch.Tensor, torch.Tensor], info: LetterboxInfo
) -> Detections:
    boxes, scores, classes = (t.cpu().numpy() for t in kept)
    return Detections(
        boxes_network_to_image(boxes, info).astype(np.float32),
        scores.astype(np.float32),
        classes.astype(np.int64),
    )


def default_threads(cores: int | None = None, load: float | None = None) -> int:
    """The torch thread count ``strawpick detect`` uses unless told: 1 on a machine of 2 cores
    or fewer (there, torch's default of one thread a core ran 4-10x slower than one thread
    whenever anything else was running), else torch's default capped at the cores the 1-minute
    load average leaves free (at least 1). ``cores`` and ``load`` default to this process's
    CPU affinity and ``os.getloadavg()``."""
    import os

    if cores is None:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        cores = cores or 1
    if cores <= 2:
        return 1
    if load is None:
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else 0.0
    free = max(1, cores - int(round(load)))
    return max(1, min(torch.get_num_threads(), cores, free))
