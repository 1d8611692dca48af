"""darknet's detection augmentation on albumentations: jitter crop and resize (or letterbox),
flip, HSV, with the boxes carried through albumentations' bbox machinery.

The random draws follow darknet's ``load_data_detection`` (AlexeyAB): each side of the crop
moves by ``uniform(-jitter, jitter)`` times the image size (plus the ``resize`` range of the last
``[yolo]`` layer), ``letter_box`` widens the crop to the network's aspect ratio, the crop is cut
out of the image (the outside filled with the image's mean colour) and resized to the network
size, flipped with probability 1/2 when ``flip=1``, then in HSV the hue is shifted by
``uniform(-hue, hue)`` of a turn, saturation and value scaled by ``rand_scale(saturation)`` and
``rand_scale(exposure)`` (a factor in ``[1, s]``, inverted half of the time). Boxes narrower or
lower than one network pixel after the crop are dropped, as darknet drops them.

All randomness comes from the ``np.random.Generator`` passed in: the parameters are drawn first
(:func:`draw_params`), then applied by fixed albumentations transforms (:func:`apply_params`),
so a sample is reproducible from its seed.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from strawpick.config import check_range, spec


@dataclass(frozen=True)
class AugmentConfig:
    """Augmentation settings, darknet's names and meanings. Defaults: yolov4.cfg's [net]."""

    hue: float = spec(0.1, lo=0.0, hi=0.5, help="hue shift range, fraction of a turn")
    saturation: float = spec(1.5, lo=1.0, hi=10.0, help="saturation scale range (rand_scale)")
    exposure: float = spec(1.5, lo=1.0, hi=10.0, help="value scale range (rand_scale)")
    flip: bool = True
    jitter: float = spec(0.3, lo=0.0, hi=0.49, help="crop side offsets, fraction of image")
    resize: float = spec(1.0, lo=0.1, hi=10.0, help="[yolo] resize: extra scale range")
    mosaic: bool = True
    mosaic_bound: bool = False
    letter_box: bool = False

    def __post_init__(self) -> None:
        check_range(self)

    @classmethod
    def from_net(cls, net: Any, yolo: Any | None = None, **overrides: Any) -> AugmentConfig:
        """From a parsed cfg's [net] options (``NetOptions`` or a mapping), with ``jitter`` and
        ``resize`` from the last [yolo] layer (darknet reads them there), then ``overrides``."""

        def get(obj: Any, key: str, default: Any) -> Any:
            if obj is None:
                return default
            if isinstance(obj, Mapping):
                return obj.get(key, default)
            return getattr(obj, key, default)

        values: dict[str, Any] = {
            "hue": float(get(net, "hue", 0.0)),
            "saturation": float(get(net, "saturation", 1.0)),
            "exposure": float(get(net, "exposure", 1.0)),
            "flip": bool(int(get(net, "flip", 1))),
            "mosaic": bool(int(get(net, "mosaic", 0))),
            "letter_box": bool(int(get(net, "letter_box", 0))),
            "jitter": float(get(yolo, "jitter", 0.0)),
            "resize": float(get(yolo, "resize", 1.0)),
        }
        unknown = sorted(set(overrides) - set(values) - {"mosaic_bound"})
        if unknown:
            raise ValueError(f"AugmentConfig: unknown override {unknown[0]!r}")
        values.update(overrides)
        return cls(**values)


@dataclass(frozen=True)
class AugmentParams:
    """One draw: crop side offsets in source pixels (positive crops in, negative pads), the
    flip, and the HSV changes."""

    pleft: int
    pright: int
    ptop: int
    pbot: int
    flip: bool
    dhue: float
    dsat: float
    dexp: float


def _rand_scale(rng: np.random.Generator, s: float) -> float:
    scale = float(rng.uniform(1.0, s)) if s > 1 else 1.0
    return scale if rng.integers(2) else 1.0 / scale


def draw_params(
    rng: np.random.Generator,
    cfg: AugmentConfig,
    image_wh: tuple[int, int],
    net_wh: tuple[int, int],
    mosaic_index: int | None = None,
) -> AugmentParams:
    """darknet's random crop, flip and colour draw for an ``image_wh`` image at ``net_wh``.

    ``mosaic_index`` (0..3): the image is one tile of a mosaic; half of the time its crop is
    moved towards the mosaic's centre so that most of it stays visible (darknet does so too).
    """
    ow, oh = image_wh
    w, h = net_wh
    dw, dh = int(ow * cfg.jitter), int(oh * cfg.jitter)
    down = 1 / cfg.resize if cfg.resize > 1 else cfg.resize
    up = 1 / cfg.resize if cfg.resize < 1 else cfg.resize
    min_rdw, min_rdh = int(ow * (1 - 1 / down) / 2), int(oh * (1 - 1 / down) / 2)
    max_rdw, max_rdh = int(ow * (1 - 1 / up) / 2), int(oh * (1 - 1 / up) / 2)
    rr1, rr2, r1, r2, r3, r4 = rng.random(6)
    flip = bool(cfg.flip and rng.integers(2))
    dhue = float(rng.uniform(-cfg.hue, cfg.hue)) if cfg.hue > 0 else 0.0
    dsat, dexp = _rand_scale(rng, cfg.saturation), _rand_scale(rng, cfg.exposure)

    def precalc(lo: float, hi: float, r: float) -> float:
        return r * (hi - lo) + lo

    pleft, pright = int(precalc(-dw, dw, r1)), int(precalc(-dw, dw, r2))
    ptop, pbot = int(precalc(-dh, dh, r3)), int(precalc(-dh, dh, r4))
    hi_w, hi_h = (0, 0) if cfg.resize < 1 else (max_rdw, max_rdh)
    pleft += int(precalc(min_rdw, hi_w, rr1))
    pright += int(precalc(min_rdw, hi_w, rr2))
    ptop += int(precalc(min_rdh, hi_h, rr1))
    pbot += int(precalc(min_rdh, hi_h, rr2))
    if cfg.letter_box:
        net_ar = w / h
        if (ow / oh) / net_ar > 1:
            delta = (ow / net_ar - oh) / 2
            ptop, pbot = int(ptop - delta), int(pbot - delta)
        else:
            delta = (oh * net_ar - ow) / 2
            pleft, pright = int(pleft - delta), int(pright - delta)
    if mosaic_index is not None and rng.integers(2) == 0:
        # darknet anchors the crop at the image edge that ends up at the mosaic's outer corner
        if (mosaic_index in (0, 2)) != flip:
            pleft, pright = 0, pleft + pright
        else:
            pleft, pright = pleft + pright, 0
        if mosaic_index in (0, 1):
            ptop, pbot = 0, ptop + pbot
        else:
            ptop, pbot = ptop + pbot, 0
    return AugmentParams(pleft, pright, ptop, pbot, flip, dhue, dsat, dexp)


def crop_resize(image: np.ndarray, p: AugmentParams, net_wh: tuple[int, int]) -> np.ndarray:
    """Cut the crop rectangle out of ``image`` (H, W, 3) uint8, the outside filled with the
    image's mean colour, and resize it to ``net_wh`` (bilinear)."""
    oh, ow = image.shape[:2]
    sw, sh = ow - p.pleft - p.pright, oh - p.ptop - p.pbot
    if sw < 1 or sh < 1:
        raise ValueError(f"crop {p} leaves no image of a {ow}x{oh} source (jitter/resize too big)")
    mean = [float(round(v)) for v in cv2.mean(image)[: image.shape[2]]]
    x0, y0 = max(0, p.pleft), max(0, p.ptop)
    x1, y1 = min(ow, p.pleft + sw), min(oh, p.ptop + sh)
    if x1 <= x0 or y1 <= y0:
        cropped = np.empty((sh, sw, image.shape[2]), dtype=image.dtype)
        cropped[...] = np.array(mean, dtype=image.dtype)
    else:
        cropped = cv2.copyMakeBorder(
            image[y0:y1, x0:x1],
            y0 - p.ptop,
            p.ptop + sh - y1,
            x0 - p.pleft,
            p.pleft + sw - x1,
            cv2.BORDER_CONSTANT,
            value=mean,
        )
    return cv2.resize(cropped, net_wh, interpolation=cv2.INTER_LINEAR)


def shift_hsv(image: np.ndarray, dhue: float, dsat: float, dexp: float) -> np.ndarray:
    """darknet's colour change of an RGB uint8 image: hue + dhue turns (wrapping), saturation
    x dsat, value x dexp (saturating at 255); per-channel lookup tables on OpenCV's 8-bit HSV."""
    if dhue == 0 and dsat == 1 and dexp == 1:
        return image
    levels = np.arange(256, dtype=np.float64)
    lut_h = np.mod(np.round(levels + 180.0 * dhue), 180).astype(np.uint8)
    lut_s = np.clip(np.round(levels * dsat), 0, 255).astype(np.uint8)
    lut_v = np.clip(np.round(levels * dexp), 0, 255).astype(np.uint8)
    h, s, v = cv2.split(cv2.cvtColor(image, cv2.COLOR_RGB2HSV))
    hsv = cv2.merge([cv2.LUT(h, lut_h), cv2.LUT(s, lut_s), cv2.LUT(v, lut_v)])
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


# --- albumentations transforms with fixed (pre-drawn) parameters ------------------------------


def albumentations() -> Any:
    """The albumentations module, imported without its update check: on import it otherwise
    asks PyPI for a newer version, a network call a training node or robot should not make."""
    os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")
    import albumentations as A

    return A


def _transforms() -> tuple[type, type]:
    """The two darknet transforms as albumentations classes (built on first use, so that
    importing this module does not import albumentations)."""
    global _CACHE
    if _CACHE is None:
        A = albumentations()

        class DarknetCrop(A.DualTransform):  # type: ignore[name-defined]
            """Crop ``params``' rectangle (padding with the mean colour) and resize to the
            network size; boxes follow."""

            def __init__(self, params: AugmentParams, net_wh: tuple[int, int]) -> None:
                super().__init__(p=1.0)
                self.crop = params
                self.net_wh = net_wh

            def apply(self, img: np.ndarray, **params: Any) -> np.ndarray:
                return crop_resize(img, self.crop, self.net_wh)

            def apply_to_bboxes(self, bboxes: np.ndarray, **params: Any) -> np.ndarray:
                oh, ow = params["shape"][:2]
                c = self.crop
                sw, sh = ow - c.pleft - c.pright, oh - c.ptop - c.pbot
                out = np.array(bboxes, dtype=np.float64, copy=True)
                out[:, [0, 2]] = (out[:, [0, 2]] * ow - c.pleft) / sw
                out[:, [1, 3]] = (out[:, [1, 3]] * oh - c.ptop) / sh
                return out

            def get_transform_init_args_names(self) -> tuple[str, ...]:
                return ("crop", "net_wh")

        class DarknetHSV(A.ImageOnlyTransform):  # type: ignore[name-defined]
            """darknet's hue shift and saturation / exposure scaling."""

            def __init__(self, dhue: float, dsat: float, dexp: float) -> None:
                super().__init__(p=1.0)
                self.dhue, self.dsat, self.dexp = dhue, dsat, dexp

            def apply(self, img: np.ndarray, **params: Any) -> np.ndarray:
                return shift_hsv(img, self.dhue, self.dsat, self.dexp)

            def get_transform_init_args_names(self) -> tuple[str, ...]:
                return ("dhue", "dsat", "dexp")

        _CACHE = (DarknetCrop, DarknetHSV)
    return _CACHE


_CACHE: tuple[type, type] | None = None


def apply_params(
    image: np.ndarray,
    boxes_xyxy: np.ndarray,
    classes: np.ndarray,
    params: AugmentParams,
    net_wh: tuple[int, int],
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Apply one draw to an RGB uint8 image (H, W, 3) and its boxes ((N, 4) xyxy pixels, (N,)
    classes). Returns the (net_h, net_w, 3) image and the kept boxes (xyxy network pixels,
    clipped to the image; boxes under one pixel wide or high dropped) with their classes."""
    A = albumentations()
    crop_cls, hsv_cls = _transforms()
    steps = [crop_cls(params, net_wh)]
    if params.flip:
        steps.append(A.HorizontalFlip(p=1.0))
    steps.append(hsv_cls(params.dhue, params.dsat, params.dexp))
    h, w = image.shape[:2]
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4).copy()
    boxes[:, [0, 2]] = np.clip(boxes[:, [0, 2]], 0, w)
    boxes[:, [1, 3]] = np.clip(boxes[:, [1, 3]], 0, h)
    keep = (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])
    bbox_params = A.BboxParams(
        format="pascal_voc", label_fields=["classes"], min_width=1.0, min_height=1.0, clip=True
    )
    pipeline = A.Compose(steps, bbox_params=bbox_params, strict=True)
    out = pipeline(image=image, bboxes=boxes[keep], classes=np.asarray(classes)[keep])
    out_boxes = np.asarray(out["bboxes"], dtype=np.float64).reshape(-1, 4)
    out_classes = np.asarray(out["classes"], dtype=np.int64).reshape(-1)
    return out["image"], out_boxes, out_classes
