"""Appearance distance to a per-track gallery of past features (Deep SORT's nearest neighbour).

Each confirmed track keeps at most ``budget`` of its most recent appearance features (L2
normalised (D,) vectors from the descriptor network). The distance of a detection to a track is
the smallest cosine distance ``1 - <f, g>`` to any feature ``g`` in the track's gallery.

Every feature enters its gallery once, in the frame its detection was matched: the gallery of a
track that is tracked for ``n`` frames holds ``min(n, budget)`` features, never more (a popular
Deep SORT package re-inserts each track's last feature every frame, so its galleries fill with
copies and its per-frame cost grows).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np


def normalize_rows(features: np.ndarray) -> np.ndarray:
    """(N, D) -> (N, D) rows scaled to unit L2 norm (zero rows stay zero)."""
    f = np.asarray(features, dtype=np.float64)
    norm = np.linalg.norm(f, axis=1, keepdims=True)
    return f / np.where(norm > 0, norm, 1.0)


class _Gallery:
    """A ring buffer of up to ``capacity`` (D,) float32 features, the newest overwriting the
    oldest (float32: the descriptor's own precision, half the memory traffic of float64)."""

    def __init__(self, capacity: int, dim: int) -> None:
        self.data = np.empty((capacity, dim), dtype=np.float32)
        self.size = 0
        self.next = 0

    def add(self, feature: np.ndarray) -> None:
        capacity = len(self.data)
        self.data[self.next] = feature
        self.next = (self.next + 1) % capacity
        self.size = min(self.size + 1, capacity)

    def samples(self) -> np.ndarray:
        return self.data[: self.size]


class NearestNeighborDistanceMetric:
    """Cosine nearest-neighbour distance to per-track galleries.

    matching_threshold: the largest cosine distance that may still match (deep_sort: 0.2).
    budget: features kept per track (deep_sort recommends 100); None keeps a growing history
    (a gallery with no budget is sized ``max_unbudgeted``).
    """

    def __init__(
        self, matching_threshold: float, budget: int | None = 100, max_unbudgeted: int = 100_000
    ) -> None:
        if budget is not None and budget < 1:
            raise ValueError(f"NearestNeighborDistanceMetric: budget must be >= 1, got {budget}")
        self.matching_threshold = float(matching_threshold)
        self.budget = budget
        self._capacity = budget if budget is not None else max_unbudgeted
        self.galleries: dict[int, _Gallery] = {}

    def partial_fit(
        self, features: np.ndarray, targets: Sequence[int], active_targets: Iterable[int]
    ) -> None:
        """Add (N, D) ``features`` to the galleries of ``targets`` (N,) track ids; drop the
        galleries of every track not in ``active_targets``."""
        features = np.asarray(features, dtype=np.float32)
        if len(features) != len(targets):
            raise ValueError(f"partial_fit: {len(features)} features for {len(targets)} targets")
        for feature, target in zip(features, targets, strict=True):
            gallery = self.galleries.get(target)
            if gallery is None:
                gallery = self.galleries[target] = _Gallery(self._capacity, len(feature))
            gallery.add(feature)
        active = set(active_targets)
        for target in [t for t in self.galleries if t not in active]:
            del self.galleries[target]

    def gallery_size(self, target: int) -> int:
        """How many features the gallery of track ``target`` holds (0 if it has none)."""
        gallery = self.galleries.get(target)
        return 0 if gallery is None else gallery.size

    def distance(
        self, features: np.ndarray, targets: Sequence[int], candidates: np.ndarray | None = None
    ) -> np.ndarray:
        """(len(targets), N) smallest cosine distance of each of the (N, D) ``features`` to
        each target's gallery; a target with an empty gallery gets distance 1 (orthogonal).

        candidates: optional (len(targets), N) bool; only those pairs are computed, the others
        get distance 1. The tracker passes the Mahalanobis gate here: a berry's gate holds one
        or two detections, so this saves most of the (budget x D) products of a crowded frame.
        """
        features = np.asarray(features, dtype=np.float32)
        cost = np.ones((len(targets), len(features)))
        if len(features) == 0:
            return cost
        rows = range(len(targets)) if candidates is None else np.flatnonzero(candidates.any(1))
        for row in rows:
            gallery = self.galleries.get(targets[int(row)])
            if gallery is None or gallery.size == 0:
                continue
            if candidates is None:
                cost[row] = 1.0 - (features @ gallery.samples().T).max(axis=1)
            else:
                cols = np.flatnonzero(candidates[row])
                cost[row, cols] = 1.0 - (features[cols] @ gallery.samples().T).max(axis=1)
        return cost
