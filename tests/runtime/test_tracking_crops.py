"""Letterboxed crops keep a berry's aspect ratio."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from strawpick.runtime.tracking.crops import crop_boxes, crop_letterboxed, crops_to_input


def test_square_berry_stays_square_in_a_tall_input():
    image = np.zeros((200, 200, 3), np.uint8)
    image[50:90, 60:100] = 255  # a 40x40 white berry
    patch = crop_letterboxed(image, np.array([60, 50, 100, 90]), (128, 64))
    ys, xs = np.nonzero(patch[..., 0] > 127)
    assert patch.shape == (128, 64, 3)
    assert xs.max() - xs.min() + 1 == 64
    assert ys.max() - ys.min() + 1 == 64  # not stretched to 128
    assert patch[:32].max() == 0 and patch[96:].max() == 0  # padded above and below


@settings(max_examples=40, deadline=None)
@given(
    st.integers(0, 150),
    st.integers(0, 150),
    st.integers(4, 120),
    st.integers(4, 120),
    st.sampled_from([(128, 64), (256, 128), (64, 64)]),
)
def test_content_aspect_ratio_is_kept(x, y, w, h, size):
    image = np.full((300, 300, 3), 200, np.uint8)
    patch = crop_letterboxed(image, np.array([x, y, x + w, y + h]), size, pad_value=0)
    ys, xs = np.nonzero(patch[..., 0])
    cw, ch = xs.max() - xs.min() + 1, ys.max() - ys.min() + 1
    bw = min(x + w, 300) - x
    bh = min(y + h, 300) - y
    # one scale for both axes (up to one pixel of rounding in the resize)
    assert abs(cw / ch - bw / bh) <= (bw / bh) * 1.5 / min(ch, cw) + 1e-9
    assert cw == size[1] or ch == size[0]


def test_batch_and_input_layout():
    image = np.random.default_rng(0).integers(0, 255, (100, 100, 3), dtype=np.uint8)
    crops = crop_boxes(image, np.array([[0, 0, 50, 50], [np.nan, 0, 1, 1], [200, 200, 300, 300]]))
    assert crops.shape == (3, 128, 64, 3)
    assert crops[1].max() == 0 and crops[2].max() == 0
    x = crops_to_input(crops)
    assert x.shape == (3, 3, 128, 64) and x.dtype == np.float32 and x.max() <= 1.0
