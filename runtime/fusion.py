"""Fusing the berries of several camera views into one set, in the arm frame.

Each view's detections are localised in that view (:func:`strawpick.runtime.localisation
.localise` with the view's own camera -> arm extrinsic), so every berry a view saw is a 3D box
in the shared arm frame. :func:`fuse` turns the views' berries into one set:

- **association**: view 0's berries start the set; every later view's berries are matched to
  the berries so far by arm-frame centre distance with the Hungarian method (one berry of a
  view joins at most one fused berry, and one fused berry takes at most one berry per view),
  a pair allowed only for the same class and within ``max_distance``. A berry left unmatched
  is a new fused berry: one that view 0 did not see (hidden behind a front berry) appears.
  Two berries closer than ``max_distance`` that one view sees apart stay two (a view never
  merges its own berries), so the distance only has to exceed the views' combined
  localisation error (a few mm each), not to separate neighbours;
- **merging**: the fused centre and size are the views' means weighted by the pixels each
  view kept for the berry (:attr:`Localisation.n_pixels`: the berry's colour with a valid
  depth). The kept pixels grow with how much of the berry a view sees and with its nearness
  (as 1 / z^2, while the depth noise grows as z^2), and a view that sees a berry partly
  behind an obstacle keeps few pixels, whose mean depth the obstacle biases; so the view that
  sees the berry best and nearest counts most, and an equal view halves the noise. The score
  is the highest of the views'.

Association runs in a fixed order (view 0, then 1, ...) and is deterministic.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from strawpick.config import check_range, spec


@dataclass(frozen=True)
class FusionConfig:
    """max_distance: the farthest two views' centres of one berry may lie apart [m]."""

    max_distance: float = spec(0.02, unit="m", lo=0.0, hi=0.2)

    def __post_init__(self) -> None:
        check_range(self)


@dataclass(frozen=True)
class ViewBerries:
    """One view's localised berries, N rows: centre (N, 3) and size (N, 3) in the arm frame
    [m], cls (N,) int class index, score (N,), weight (N,) > 0 (the kept pixels)."""

    centre: np.ndarray
    size: np.ndarray
    cls: np.ndarray
    score: np.ndarray
    weight: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.centre)
        if self.centre.shape != (n, 3) or self.size.shape != (n, 3):
            raise ValueError(f"ViewBerries: centre {self.centre.shape}, size {self.size.shape}")
        for name in ("cls", "score", "weight"):
            if getattr(self, name).shape != (n,):
                raise ValueError(f"ViewBerries.{name}: expected ({n},)")

    def __len__(self) -> int:
        return len(self.centre)


@dataclass(frozen=True)
class Fused:
    """M fused berries: centre, size (M, 3), cls, score (M,), and members (M, V) int: the row
    of each view's berry in it, -1 where that view did not see it."""

    centre: np.ndarray
    size: np.ndarray
    cls: np.ndarray
    score: np.ndarray
    members: np.ndarray

    def __len__(self) -> int:
        return len(self.centre)


def fuse(views: Sequence[ViewBerries], config: FusionConfig | None = None) -> Fused:
    """One set of berries from every view's (see the module doc for the rule)."""
    config = config or FusionConfig()
    n_views = len(views)
    if n_views == 0:
        raise ValueError("fuse: no view")
    members: list[list[int]] = []
    wsum: list[float] = []
    csum: list[np.ndarray] = []
    ssum: list[np.ndarray] = []
    cls: list[int] = []
    score: list[float] = []
    for v, view in enumerate(views):
        matched: dict[int, int] = {}
        if members and len(view):
            centres = np.array([c / w for c, w in zip(csum, wsum, strict=True)])
            d = np.linalg.norm(view.centre[:, None, :] - centres[None, :, :], axis=2)
            ok = (view.cls[:, None] == np.array(cls)[None, :]) & (d <= config.max_distance)
            if ok.any():
                big = 1e6
                rows, cols = linear_sum_assignment(np.where(ok, d, big))
                matched = {int(r): int(c) for r, c in zip(rows, cols, strict=True) if ok[r, c]}
        for i in range(len(view)):
            w = max(float(view.weight[i]), 1e-9)
            k = matched.get(i)
            if k is None:
                members.append([-1] * n_views)
                wsum.append(0.0)
                csum.append(np.zeros(3))
                ssum.append(np.zeros(3))
                cls.append(int(view.cls[i]))
                score.append(float(view.score[i]))
                k = len(members) - 1
            members[k][v] = i
            wsum[k] += w
            csum[k] = csum[k] + w * view.centre[i]
            ssum[k] = ssum[k] + w * view.size[i]
            score[k] = max(score[k], float(view.score[i]))
    m = len(members)
    w_arr = np.array(wsum, np.float64).reshape(m, 1)
    return Fused(
        np.array(csum, np.float64).reshape(m, 3) / np.maximum(w_arr, 1e-12),
        np.array(ssum, np.float64).reshape(m, 3) / np.maximum(w_arr, 1e-12),
        np.array(cls, np.int64),
        np.array(score, np.float64),
        np.array(members, np.int64).reshape(m, n_views),
    )
