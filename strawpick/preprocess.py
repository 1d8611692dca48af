"""darknet's image preprocessing for the detector: plain resize or letterbox, and the way back.

A deliberate design choice: this geometry lives in the core package (numpy only, no torch),
because the PyTorch detector (``strawpick.models.inference``) and the ONNX runtime on the robot
must feed the network the same pixels and map its boxes back the same way; one implementation
shared by both is the only way to keep them from drifting apart.

darknet's semantics, reproduced exactly:

- pixels become float32 ``value / 255`` first, then are resized in float (``load_image``);
- ``resize_image`` is darknet's own two-pass bilinear interpolation with aligned corners
  (scale ``(src - 1) / (dst - 1)``), computed here in float32 as darknet computes it;
- ``letterbox_image`` scales to fit keeping the aspect ratio (integer sizes
  ``src_h * net_w / src_w`` or ``src_w * net_h / src_h``), fills with grey 0.5 and places the
  image at ``((net_w - new_w) / 2, (net_h - new_h) / 2)``, integer division.

Boxes go back to the original image through the same scale and offset (darknet's
``correct_yolo_boxes`` uses a half-pixel-exact offset ``(net_w - new_w) / 2.`` as float; here
the integer offset the image was actually placed at is used, which differs by at most half a
network pixel when ``net_w - new_w`` is odd).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

LETTERBOX_FILL = 0.5


@dataclass(frozen=True)
class LetterboxInfo:
    """Where the original image went in the network input.

    src_w, src_h: original image size (pixels). net_w, net_h: network input size.
    new_w, new_h: size of the resized image inside the input. dx, dy: its top-left corner.
    letterbox: False for a plain (stretching) resize, where new = net and dx = dy = 0.
    """

    src_w: int
    src_h: int
    net_w: int
    net_h: int
    new_w: int
    new_h: int
    dx: int
    dy: int
    letterbox: bool


@dataclass(frozen=True)
class Preprocessed:
    """tensor: (3, net_h, net_w) float32 RGB in [0, 1]; info: how to map boxes back."""

    tensor: np.ndarray
    info: LetterboxInfo


def _axis_weights(src: int, dst: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """darknet's sample positions along one axis: index, fraction, and a last-sample mask."""
    scale = np.float32(src - 1) / np.float32(dst - 1) if dst > 1 else np.float32(0)
    pos = np.arange(dst, dtype=np.float32) * scale
    index = pos.astype(np.int64)
    frac = (pos - index.astype(np.float32)).astype(np.float32)
    last = np.arange(dst) == dst - 1
    if src == 1:
        last[:] = True
    return np.minimum(index, src - 1), frac, last


def darknet_resize(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """darknet's ``resize_image`` on an (H, W, C) float32 image -> (height, width, C) float32."""
    image = np.asarray(image, dtype=np.float32)
    src_h, src_w = image.shape[:2]
    if width < 1 or height < 1:
        raise ValueError(f"darknet_resize: target size {width}x{height} must be positive")
    # pass 1, along x: the last column (or a 1-wide source) copies the last source column
    ix, dx, last_x = _axis_weights(src_w, width)
    right = np.minimum(ix + 1, src_w - 1)
    wx = dx[None, :, None]
    part = (1 - wx) * image[:, ix] + wx * image[:, right]
    part[:, last_x] = image[:, src_w - 1][:, None]
    # pass 2, along y: (1 - dy) * row iy, plus dy * row iy + 1 except on the last row
    iy, dy, last_y = _axis_weights(src_h, height)
    below = np.minimum(iy + 1, src_h - 1)
    wy = dy[:, None, None]
    out = (1 - wy) * part[iy]
    add = wy * part[below]
    add[last_y] = 0
    return (out + add).astype(np.float32)


def to_float(image_rgb: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB -> (H, W, 3) float32 in [0, 1] (darknet: ``(float)(v / 255.)``)."""
    image_rgb = np.asarray(image_rgb)
    if image_rgb.ndim != 3 or image_rgb.shape[2] != 3 or image_rgb.dtype != np.uint8:
        raise ValueError(
            f"expected an (H, W, 3) uint8 RGB image, got {image_rgb.shape} {image_rgb.dtype}"
        )
    return (image_rgb.astype(np.float64) / 255.0).astype(np.float32)


def letterbox_geometry(
    src_w: int, src_h: int, net_w: int, net_h: int, letterbox: bool
) -> LetterboxInfo:
    """The placement darknet's ``letterbox_image`` (or plain ``resize_image``) uses."""
    if not letterbox:
        return LetterboxInfo(src_w, src_h, net_w, net_h, net_w, net_h, 0, 0, False)
    if net_w / src_w < net_h / src_h:
        new_w, new_h = net_w, (src_h * net_w) // src_w
    else:
        new_w, new_h = (src_w * net_h) // src_h, net_h
    new_w, new_h = max(new_w, 1), max(new_h, 1)
    return LetterboxInfo(
        src_w, src_h, net_w, net_h, new_w, new_h, (net_w - new_w) // 2, (net_h - new_h) // 2, True
    )


def preprocess(
    image_rgb: np.ndarray, net_w: int, net_h: int, letterbox: bool = False
) -> Preprocessed:
    """(H, W, 3) uint8 RGB -> the network input (3, net_h, net_w) float32 and its geometry."""
    image = to_float(image_rgb)
    info = letterbox_geometry(image.shape[1], image.shape[0], net_w, net_h, letterbox)
    resized = darknet_resize(image, info.new_w, info.new_h)
    if letterbox:
        canvas = np.full((net_h, net_w, 3), LETTERBOX_FILL, dtype=np.float32)
        canvas[info.dy : info.dy + info.new_h, info.dx : info.dx + info.new_w] = resized
        resized = canvas
    return Preprocessed(np.ascontiguousarray(resized.transpose(2, 0, 1)), info)


def boxes_network_to_image(
    boxes_xyxy: np.ndarray, info: LetterboxInfo, clip: bool = True
) -> np.ndarray:
    """(N, 4) xyxy pixels of the network input -> (N, 4) xyxy pixels of the original image.

    Clipped to the image by default (darknet clips when it draws and reports boxes).
    """
    b = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    sx, sy = info.src_w / info.new_w, info.src_h / info.new_h
    out = np.stack(
        [
            (b[:, 0] - info.dx) * sx,
            (b[:, 1] - info.dy) * sy,
            (b[:, 2] - info.dx) * sx,
            (b[:, 3] - info.dy) * sy,
        ],
        axis=1,
    )
    if clip:
        out[:, [0, 2]] = np.clip(out[:, [0, 2]], 0, info.src_w)
        out[:, [1, 3]] = np.clip(out[:, [1, 3]], 0, info.src_h)
    return out


def boxes_image_to_network(boxes_xyxy: np.ndarray, info: LetterboxInfo) -> np.ndarray:
    """(N, 4) xyxy pixels of the original image -> (N, 4) xyxy pixels of the network input."""
    b = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    sx, sy = info.new_w / info.src_w, info.new_h / info.src_h
    return np.stack(
        [
            b[:, 0] * sx + info.dx,
            b[:, 1] * sy + info.dy,
            b[:, 2] * sx + info.dx,
            b[:, 3] * sy + info.dy,
        ],
        axis=1,
    )
