"""darknet preprocessing (core, numpy only): resize, letterbox, and boxes back and forth."""

import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from strawpick.preprocess import (
    boxes_image_to_network,
    boxes_network_to_image,
    darknet_resize,
    letterbox_geometry,
    preprocess,
)


def _darknet_resize_reference(im: np.ndarray, w: int, h: int) -> np.ndarray:
    """darknet's resize_image written pixel by pixel, as in image.c (float32 throughout)."""
    f32 = np.float32
    src_h, src_w, c = im.shape
    part = np.zeros((src_h, w, c), f32)
    w_scale = f32(src_w - 1) / f32(w - 1)
    h_scale = f32(src_h - 1) / f32(h - 1)
    for r in range(src_h):
        for col in range(w):
            if col == w - 1 or src_w == 1:
                part[r, col] = im[r, src_w - 1]
            else:
                sx = f32(col) * w_scale
                ix = int(sx)
                dx = f32(sx - f32(ix))
                part[r, col] = (f32(1) - dx) * im[r, ix] + dx * im[r, ix + 1]
    out = np.zeros((h, w, c), f32)
    for r in range(h):
        sy = f32(r) * h_scale
        iy = int(sy)
        dy = f32(sy - f32(iy))
        out[r] = (f32(1) - dy) * part[iy]
        if r == h - 1 or src_h == 1:
            continue
        out[r] += dy * part[iy + 1]
    return out


@pytest.mark.parametrize(("src", "dst"), [((7, 11), (5, 4)), ((4, 3), (9, 13)), ((1, 6), (3, 4))])
def test_resize_equals_darknet_resize_image(src, dst):
    rng = np.random.default_rng(1)
    im = rng.random((*src, 3), dtype=np.float32)
    got = darknet_resize(im, *dst)
    np.testing.assert_array_equal(got, _darknet_resize_reference(im, *dst))


def test_resize_keeps_corners_and_identity():
    im = np.random.default_rng(2).random((6, 8, 3), dtype=np.float32)
    np.testing.assert_array_equal(darknet_resize(im, 8, 6), im)
    big = darknet_resize(im, 31, 17)
    assert big[0, 0].tolist() == im[0, 0].tolist()
    np.testing.assert_allclose(big[-1, -1], im[-1, -1], rtol=1e-6)


def test_letterbox_geometry_and_grey_fill():
    image = np.full((480, 640, 3), 200, np.uint8)
    p = preprocess(image, 416, 416, letterbox=True)
    i = p.info
    assert (i.new_w, i.new_h, i.dx, i.dy) == (416, 312, 0, 52)
    assert p.tensor.shape == (3, 416, 416) and p.tensor.dtype == np.float32
    assert np.all(p.tensor[:, :52] == 0.5) and np.all(p.tensor[:, 364:] == 0.5)
    assert np.allclose(p.tensor[:, 52:364], np.float32(200 / 255))


def test_plain_resize_stretches():
    image = np.zeros((100, 300, 3), np.uint8)
    image[..., 0] = 255
    p = preprocess(image, 96, 64)
    assert p.info == letterbox_geometry(300, 100, 96, 64, False)
    assert np.all(p.tensor[0] == 1.0) and np.all(p.tensor[1:] == 0.0)


def test_rejects_non_rgb_uint8():
    with pytest.raises(ValueError, match="uint8 RGB"):
        preprocess(np.zeros((10, 10), np.uint8), 32, 32)


@settings(max_examples=60, deadline=None)
@given(
    src_w=st.integers(8, 2000),
    src_h=st.integers(8, 2000),
    net=st.sampled_from([(416, 416), (96, 64), (256, 320)]),
    letterbox=st.booleans(),
    box=st.tuples(*[st.floats(0, 1) for _ in range(4)]),
)
def test_boxes_round_trip(src_w, src_h, net, letterbox, box):
    info = letterbox_geometry(src_w, src_h, *net, letterbox)
    x1, x2 = sorted((box[0] * src_w, box[2] * src_w))
    y1, y2 = sorted((box[1] * src_h, box[3] * src_h))
    original = np.array([[x1, y1, x2, y2]])
    on_net = boxes_image_to_network(original, info)
    assert np.all(on_net[:, [0, 2]] >= info.dx - 1e-6)
    assert np.all(on_net[:, [0, 2]] <= info.dx + info.new_w + 1e-6)
    np.testing.assert_allclose(boxes_network_to_image(on_net, info), original, atol=1e-6)


def test_boxes_outside_the_image_are_clipped():
    info = letterbox_geometry(640, 480, 416, 416, True)
    back = boxes_network_to_image(np.array([[-10.0, 0.0, 500.0, 416.0]]), info)
    assert back.tolist() == [[0.0, 0.0, 640.0, 480.0]]


def test_preprocess_imports_no_torch():
    code = "import sys, strawpick.preprocess; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
