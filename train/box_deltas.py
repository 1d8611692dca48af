"""darknet's box IoU family and its hand-derived box deltas, vectorised.

darknet does not differentiate a loss: its ``[yolo]`` layer writes a *delta* (the direction that
improves the prediction, ``-dL/dz``) for every raw output. For the box it uses ``dx_box_iou``
from ``src/box.c``, a hand-written gradient of IoU / GIoU / DIoU / CIoU with respect to the
predicted box centre and size, with its own simplifications (no chain rule through the logistic
of x, y; ``exp(tw)`` applied to w, h; width and height derivatives not halved). This module
re-derives those expressions over tensors of boxes so that the loss in
:mod:`strawpick.train.yolo_loss` can give the network exactly darknet's gradient.

Boxes are ``(..., 4)`` ``cx, cy, w, h`` normalised to the network input (0..1), as darknet holds
them in the yolo layer.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

IOU_KINDS = ("iou", "giou", "diou", "ciou", "mse")


def _split(box: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    return box[..., 0], box[..., 1], box[..., 2], box[..., 3]


def box_iou_cxcywh(a: Tensor, b: Tensor) -> Tensor:
    """darknet's ``box_iou``: (...,4) cxcywh x (...,4) -> (...), 0 where I or U is 0."""
    ax, ay, aw, ah = _split(a)
    bx, by, bw, bh = _split(b)
    iw = torch.minimum(ax + aw / 2, bx + bw / 2) - torch.maximum(ax - aw / 2, bx - bw / 2)
    ih = torch.minimum(ay + ah / 2, by + bh / 2) - torch.maximum(ay - ah / 2, by - bh / 2)
    inter = torch.where((iw < 0) | (ih < 0), torch.zeros_like(iw), iw * ih)
    union = aw * ah + bw * bh - inter
    ok = (inter != 0) & (union != 0)
    return torch.where(ok, inter / torch.where(ok, union, torch.ones_like(union)), 0.0)


def box_iou_kind(a: Tensor, b: Tensor, kind: str) -> Tensor:
    """darknet's ``box_iou_kind``: IoU, GIoU, DIoU (with its ``(d/c)^0.6`` term) or CIoU."""
    iou = box_iou_cxcywh(a, b)
    if kind in ("iou", "mse"):
        return iou
    ax, ay, aw, ah = _split(a)
    bx, by, bw, bh = _split(b)
    cw = torch.maximum(ax + aw / 2, bx + bw / 2) - torch.minimum(ax - aw / 2, bx - bw / 2)
    ch = torch.maximum(ay + ah / 2, by + bh / 2) - torch.minimum(ay - ah / 2, by - bh / 2)
    if kind == "giou":
        c = cw * ch
        union = aw * ah + bw * bh - iou_intersection(a, b)
        return torch.where(c == 0, iou, iou - (c - union) / torch.where(c == 0, 1.0, c))
    c = cw * cw + ch * ch
    d = (ax - bx) ** 2 + (ay - by) ** 2
    safe_c = torch.where(c == 0, 1.0, c)
    if kind == "diou":
        return torch.where(c == 0, iou, iou - (d / safe_c) ** 0.6)
    if kind == "ciou":
        v = 4 / math.pi**2 * (torch.atan(bw / bh) - torch.atan(aw / ah)) ** 2
        alpha = v / (1 - iou + v + 1e-6)
        return torch.where(c == 0, iou, iou - (d / safe_c + alpha * v))
    raise ValueError(f"iou kind {kind!r} is not one of {IOU_KINDS}")


def iou_intersection(a: Tensor, b: Tensor) -> Tensor:
    """The clamped intersection area darknet's ``box_intersection`` gives."""
    ax, ay, aw, ah = _split(a)
    bx, by, bw, bh = _split(b)
    iw = torch.minimum(ax + aw / 2, bx + bw / 2) - torch.maximum(ax - aw / 2, bx - bw / 2)
    ih = torch.minimum(ay + ah / 2, by + bh / 2) - torch.maximum(ay - ah / 2, by - bh / 2)
    return torch.where((iw < 0) | (ih < 0), torch.zeros_like(iw), iw * ih)


def _where(cond: Tensor, a: Tensor | float, b: Tensor) -> Tensor:
    return torch.where(cond, a, b)


def dx_box_iou(pred: Tensor, truth: Tensor, kind: str) -> Tensor:
    """darknet's ``dx_box_iou``: (P, 4) pred, (P, 4) truth -> (P, 4) ``dx, dy, dw, dh``.

    The increase direction of the chosen IoU with respect to the prediction's centre and size
    (normalised units), exactly as darknet's hand derivation gives it, including its quirks: the
    intersection is the unclamped product ``Iw * Ih``, the w/h terms are ``d/dr - d/dl`` (not
    halved), and when the boxes do not overlap only the GIoU/DIoU/CIoU penalty term remains.
    """
    px, py, pw, ph = _split(pred)
    tx, ty, tw, th = _split(truth)
    p_t, p_b, p_l, p_r = py - ph / 2, py + ph / 2, px - pw / 2, px + pw / 2
    t_t, t_b, t_l, t_r = ty - th / 2, ty + th / 2, tx - tw / 2, tx + tw / 2
    area_p = (p_b - p_t) * (p_r - p_l)
    area_t = (t_b - t_t) * (t_r - t_l)
    ih = torch.minimum(p_b, t_b) - torch.maximum(p_t, t_t)
    iw = torch.minimum(p_r, t_r) - torch.maximum(p_l, t_l)
    inter = iw * ih
    union = area_p + area_t - inter
    dist2 = (px - tx) ** 2 + (py - ty) ** 2
    g_cw = torch.maximum(p_r, t_r) - torch.minimum(p_l, t_l)
    g_ch = torch.maximum(p_b, t_b) - torch.minimum(p_t, t_t)
    g_c = g_cw * g_ch
    zero = torch.zeros_like(px)
    # derivatives of the prediction area, the intersection, the union and the enclosing area
    # with respect to the prediction's top, bottom, left and right edges
    d_area = {"t": -(p_r - p_l), "b": p_r - p_l, "l": -(p_b - p_t), "r": p_b - p_t}
    d_inter = {
        "t": _where(p_t > t_t, -iw, zero),
        "b": _where(p_b < t_b, iw, zero),
        "l": _where(p_l > t_l, -ih, zero),
        "r": _where(p_r < t_r, ih, zero),
    }
    d_union = {k: d_area[k] - d_inter[k] for k in d_area}
    d_encl = {
        "t": _where(p_t < t_t, -g_cw, zero),
        "b": _where(p_b > t_b, g_cw, zero),
        "l": _where(p_l < t_l, -g_ch, zero),
        "r": _where(p_r > t_r, g_ch, zero),
    }
    u2 = union * union
    p = {k: _where(union > 0, (union * d_inter[k] - inter * d_union[k]) / u2, zero) for k in "tblr"}
    disjoint = (iw <= 0) | (ih <= 0)
    if kind == "giou":
        c2 = g_c * g_c
        for k in "tblr":
            term = (g_c * d_union[k] - union * d_encl[k]) / c2
            p[k] = torch.where(disjoint, term, torch.where(g_c > 0, p[k] + term, p[k]))
    grad = torch.stack([p["l"] + p["r"], p["t"] + p["b"], p["r"] - p["l"], p["b"] - p["t"]], -1)
    if kind in ("diou", "ciou"):
        grad = _add_distance_terms(grad, pred, truth, dist2, disjoint, kind, inter, union)
    return grad


def _add_distance_terms(
    grad: Tensor,
    pred: Tensor,
    truth: Tensor,
    dist2: Tensor,
    disjoint: Tensor,
    kind: str,
    inter: Tensor,
    union: Tensor,
) -> Tensor:
    """The DIoU centre-distance term (and CIoU's aspect term) of ``dx_box_iou``."""
    px, py, pw, ph = _split(pred)
    tx, ty, tw, th = _split(truth)
    zero = torch.zeros_like(px)
    c_l = torch.minimum(px - pw / 2, tx - tw / 2)
    c_r = torch.maximum(px + pw / 2, tx + tw / 2)
    c_t = torch.minimum(py - ph / 2, ty - th / 2)
    c_b = torch.maximum(py + ph / 2, ty + th / 2)
    cw, ch = c_r - c_l, c_b - c_t
    c = cw * cw + ch * ch
    left_out, right_out = (px - pw / 2) < (tx - tw / 2), (px + pw / 2) > (tx + tw / 2)
    top_out, bot_out = (py - ph / 2) < (ty - th / 2), (py + ph / 2) > (ty + th / 2)
    dcw_dx = _where(right_out, 1.0, zero) - _where(left_out, 1.0, zero)
    dcw_dw = _where(right_out, 0.5, zero) - _where(left_out, -0.5, zero)
    dch_dy = _where(bot_out, 1.0, zero) - _where(top_out, 1.0, zero)
    dch_dh = _where(bot_out, 0.5, zero) - _where(top_out, -0.5, zero)
    cc = c * c
    extra = torch.stack(
        [
            (2 * (tx - px) * c - 2 * cw * dcw_dx * dist2) / cc,
            (2 * (ty - py) * c - 2 * ch * dch_dy * dist2) / cc,
            2 * cw * dcw_dw * dist2 / cc,
            2 * ch * dch_dh * dist2 / cc,
        ],
        -1,
    )
    if kind == "ciou":
        datan = torch.atan(tw / th) - torch.atan(pw / ph)
        ar_loss = 4 / math.pi**2 * datan * datan
        alpha = ar_loss / (1 - inter / union + ar_loss + 1e-6)
        ar_dw = 8 / math.pi**2 * datan * ph
        ar_dh = -8 / math.pi**2 * datan * pw
        extra = extra + torch.stack([zero, zero, alpha * ar_dw, alpha * ar_dh], -1)
    positive_c = (c > 0).unsqueeze(-1)
    grad = torch.where(positive_c, grad + extra, grad)
    return torch.where(disjoint.unsqueeze(-1), extra, grad)


def fix_nan_inf(x: Tensor) -> Tensor:
    """darknet's ``fix_nan_inf``: non-finite values become 0."""
    return torch.where(torch.isfinite(x), x, torch.zeros_like(x))
