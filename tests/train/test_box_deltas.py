"""The vectorised dx_box_iou against a scalar, line-by-line reading of darknet's src/box.c."""

from __future__ import annotations

import math

import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from strawpick.train.box_deltas import box_iou_kind, dx_box_iou


def darknet_dx(p: list[float], t: list[float], kind: str) -> list[float]:
    """Scalar darknet ``dx_box_iou`` (cx, cy, w, h boxes) -> dx, dy, dw, dh."""
    px, py, pw, ph = p
    tx, ty, tw, th = t
    pt, pb, pl, pr = py - ph / 2, py + ph / 2, px - pw / 2, px + pw / 2
    tt, tb, tl, tr = ty - th / 2, ty + th / 2, tx - tw / 2, tx + tw / 2
    x_area, t_area = (pb - pt) * (pr - pl), (tb - tt) * (tr - tl)
    ih, iw = min(pb, tb) - max(pt, tt), min(pr, tr) - max(pl, tl)
    inter = iw * ih
    union = x_area + t_area - inter
    s = (px - tx) ** 2 + (py - ty) ** 2
    gcw, gch = max(pr, tr) - min(pl, tl), max(pb, tb) - min(pt, tt)
    gc = gcw * gch
    dx_ = {"t": -(pr - pl), "b": pr - pl, "l": -(pb - pt), "r": pb - pt}
    di = {
        "t": -iw if pt > tt else 0,
        "b": iw if pb < tb else 0,
        "l": -ih if pl > tl else 0,
        "r": ih if pr < tr else 0,
    }
    du = {k: dx_[k] - di[k] for k in dx_}
    dc = {
        "t": -gcw if pt < tt else 0,
        "b": gcw if pb > tb else 0,
        "l": -gch if pl < tl else 0,
        "r": gch if pr > tr else 0,
    }
    g = {k: (union * di[k] - inter * du[k]) / union**2 if union > 0 else 0.0 for k in "tblr"}
    if kind == "giou":
        for k in "tblr":
            term = (gc * du[k] - union * dc[k]) / gc**2
            g[k] = term if (iw <= 0 or ih <= 0) else (g[k] + term if gc > 0 else g[k])
    out = [g["l"] + g["r"], g["t"] + g["b"], g["r"] - g["l"], g["b"] - g["t"]]
    if kind in ("diou", "ciou"):
        cw, ch = gcw, gch
        c = cw * cw + ch * ch
        dcw_dx = (1 if pr > tr else 0) - (1 if pl < tl else 0)
        dcw_dw = (0.5 if pr > tr else 0) + (0.5 if pl < tl else 0)
        dch_dy = (1 if pb > tb else 0) - (1 if pt < tt else 0)
        dch_dh = (0.5 if pb > tb else 0) + (0.5 if pt < tt else 0)
        extra = [
            (2 * (tx - px) * c - 2 * cw * dcw_dx * s) / c**2,
            (2 * (ty - py) * c - 2 * ch * dch_dy * s) / c**2,
            2 * cw * dcw_dw * s / c**2,
            2 * ch * dch_dh * s / c**2,
        ]
        if kind == "ciou":
            da = math.atan(tw / th) - math.atan(pw / ph)
            v = 4 / math.pi**2 * da * da
            alpha = v / (1 - inter / union + v + 1e-6)
            extra[2] += alpha * 8 / math.pi**2 * da * ph
            extra[3] += alpha * -8 / math.pi**2 * da * pw
        if c > 0:
            out = [o + e for o, e in zip(out, extra, strict=True)]
        if iw <= 0 or ih <= 0:
            out = extra
    return out


box = st.tuples(
    st.floats(0.2, 0.8), st.floats(0.2, 0.8), st.floats(0.05, 0.5), st.floats(0.05, 0.5)
)


@settings(max_examples=200, deadline=None)
@given(box, box, st.sampled_from(["iou", "giou", "diou", "ciou"]))
def test_vectorised_equals_scalar_darknet(p: tuple, t: tuple, kind: str) -> None:
    got = dx_box_iou(
        torch.tensor([p], dtype=torch.float64), torch.tensor([t], dtype=torch.float64), kind
    )[0]
    want = torch.tensor(darknet_dx(list(p), list(t), kind), dtype=torch.float64)
    assert torch.allclose(got, want, rtol=1e-9, atol=1e-12), (got - want, kind)


def test_iou_kinds_on_known_boxes() -> None:
    a = torch.tensor([[0.5, 0.5, 0.2, 0.2]], dtype=torch.float64)
    b = torch.tensor([[0.6, 0.5, 0.2, 0.2]], dtype=torch.float64)
    iou = 0.02 / 0.06
    assert float(box_iou_kind(a, b, "iou")) == pytest_approx(iou)
    assert float(box_iou_kind(a, b, "giou")) == pytest_approx(iou - (0.06 - 0.06) / 0.06)
    d = (0.1**2) / (0.3**2 + 0.2**2)
    assert float(box_iou_kind(a, b, "diou")) == pytest_approx(iou - d**0.6)
    assert float(box_iou_kind(a, b, "ciou")) == pytest_approx(iou - d)  # same aspect: v = 0


def pytest_approx(x: float) -> object:
    import pytest

    return pytest.approx(x, rel=1e-9)
