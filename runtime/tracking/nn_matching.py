"""Appearance distance to a per-track gallery of past features (Deep SORT's nearest neighbour).

Each confirmed track keeps at most ``budget`` of its most recent appearance features (L2
normalised (D,) vectors from the descriptor network). The distance of a detection to a track is
the smallest cosine distance ``1 - <f, g>`` to any feature ``g`` in the track's gallery.

Every feature enters its gallery once, in the frame its detection was matched: the gallery of a
track that is tracked for ``n`` frames holds ``min(n, budget)`` features, never more (a popular
Deep SORT package re-inserts each track's last feature every frame, so its galleries fill with
copies and its per-frame cost grows).

All galleries live in one ``(rows, slots, D)`` float32 array (the descriptor's own precision,
half the memory traffic of float64), one row per track, each row a ring buffer (the newest
feature overwrites the oldest) with its own fill count. The rows in use are kept contiguous (a
dropped gallery's row is refilled with the last one), so a frame's distances are one batched
product of the stacked galleries with each row's gated detections and a max over the filled
slots, instead of one small product per track: at 30 berries that Python loop cost more than
the arithmetic.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import numpy as np


def normalize_rows(features: np.ndarray, dtype: type[np.generic] = np.float64) -> np.ndarray:
    """(N, D) -> (N, D) rows scaled to unit L2 norm (zero rows stay zero), computed in
    ``dtype`` (the tracker's float32: the galleries' precision)."""
    f = np.asarray(features, dtype=dtype)
    norm = np.linalg.norm(f, axis=1, keepdims=True)
    return f / np.where(norm > 0, norm, 1.0).astype(dtype)


class Gallery:
    """One track's gallery as the metric holds it now (for inspection, not the hot path).

    size: features held. samples(): (size, D) float32 in ring-buffer slot order, a read-only
    view that is valid until the metric next changes.
    """

    def __init__(self, samples: np.ndarray) -> None:
        self._samples = samples.view()
        self._samples.flags.writeable = False
        self.size = len(samples)

    def samples(self) -> np.ndarray:
        return self._samples


class NearestNeighborDistanceMetric:
    """Cosine nearest-neighbour distance to per-track galleries.

    matching_threshold: the largest cosine distance that may still match (deep_sort: 0.2).
    budget: features kept per track (deep_sort recommends 100); None keeps a growing history
    (a gallery with no budget holds at most ``max_unbudgeted``). Storage grows on demand (rows
    and slots doubling), so an unbudgeted metric allocates only what its longest track needs.
    """

    def __init__(
        self, matching_threshold: float, budget: int | None = 100, max_unbudgeted: int = 100_000
    ) -> None:
        if budget is not None and budget < 1:
            raise ValueError(f"NearestNeighborDistanceMetric: budget must be >= 1, got {budget}")
        self.matching_threshold = float(matching_threshold)
        self.budget = budget
        self._capacity = budget if budget is not None else max_unbudgeted
        self._data = np.empty((0, 0, 0), dtype=np.float32)  # (rows, slots, D), D set on use
        self._sizes = np.zeros(0, dtype=np.int64)  # features held, per row in use
        self._next = np.zeros(0, dtype=np.int64)  # the slot the next feature goes to
        self._row: dict[int, int] = {}  # track id -> row
        self._targets: list[int] = []  # row -> track id

    @property
    def n_galleries(self) -> int:
        """How many tracks hold a gallery."""
        return len(self._targets)

    @property
    def galleries(self) -> dict[int, Gallery]:
        """Track id -> its gallery (every track holding one), views of the storage."""
        return {
            target: Gallery(self._data[row, : self._sizes[row]])
            for row, target in enumerate(self._targets)
        }

    def partial_fit(
        self, features: np.ndarray, targets: Sequence[int], active_targets: Iterable[int]
    ) -> None:
        """Add (N, D) ``features`` to the galleries of ``targets`` (N,) track ids, in order (as
        N single additions would); drop the galleries of every track not in ``active_targets``."""
        features = np.asarray(features, dtype=np.float32)
        if len(features) != len(targets):
            raise ValueError(f"partial_fit: {len(features)} features for {len(targets)} targets")
        if len(features):
            self._add(features.reshape(len(features), -1), targets)
        active = set(active_targets)
        for target in [t for t in self._targets if t not in active]:
            self._drop(target)

    def gallery_size(self, target: int) -> int:
        """How many features the gallery of track ``target`` holds (0 if it has none)."""
        row = self._row.get(target)
        return 0 if row is None else int(self._sizes[row])

    def distance(
        self, features: np.ndarray, targets: Sequence[int], candidates: np.ndarray | None = None
    ) -> np.ndarray:
        """(len(targets), N) smallest cosine distance of each of the (N, D) ``features`` to
        each target's gallery; a target with an empty gallery gets distance 1 (orthogonal).

        candidates: optional (len(targets), N) bool; only those pairs are computed, the others
        get distance 1. The tracker passes the Mahalanobis gate here: a berry's gate holds one
        or two detections, so each gallery row is multiplied with only a few feature columns.
        """
        features = np.asarray(features, dtype=np.float32)
        cost = np.ones((len(targets), len(features)))
        if len(features) == 0 or not self._targets:
            return cost
        rows = np.array([self._row.get(t, -1) for t in targets], dtype=np.intp)
        held = (rows >= 0)[:, None]  # targets without a gallery keep distance 1
        wanted = np.broadcast_to(held, cost.shape) if candidates is None else candidates & held
        pair_targets, pair_cols = np.nonzero(wanted)
        if len(pair_targets) == 0:
            return cost
        # The queries of gallery row r, packed: its k-th wanted detection's feature at [r, k].
        pair_rows = rows[pair_targets]
        counts, rank = _rank_in_group(pair_rows, len(self._targets))
        queries = np.zeros((len(counts), int(counts.max()), features.shape[1]), np.float32)
        queries[pair_rows, rank] = features[pair_cols]
        slots = int(self._sizes.max())
        # (rows, width, slots): each query against every slot of its row's gallery
        similarity = np.matmul(queries, self._data[: len(counts), :slots].transpose(0, 2, 1))
        unused = np.arange(slots) >= self._sizes[:, None]  # ring slots not filled yet
        if unused.any():
            np.copyto(similarity, -np.inf, where=unused[:, None, :])
        nearest = 1.0 - similarity.max(axis=2)  # (rows, width)
        cost[pair_targets, pair_cols] = nearest[pair_rows, rank]
        return cost

    # --- storage --------------------------------------------------------------------------

    def _add(self, features: np.ndarray, targets: Sequence[int]) -> None:
        """Append each feature to its target's ring buffer; only the newest ``capacity`` of a
        target's features in this call can survive, so only those are written (once each)."""
        dim = features.shape[1]
        if self._targets and dim != self._data.shape[2]:
            raise ValueError(
                f"partial_fit: features of dimension {dim}, galleries hold D = "
                f"{self._data.shape[2]}"
            )
        row_of: list[int] = []
        for target in targets:
            row = self._row.get(target)
            if row is None:  # a new gallery: the next row
                row = self._row[target] = len(self._targets)
                self._targets.append(target)
            row_of.append(row)
        grown = len(self._targets) - len(self._sizes)
        if grown:
            self._sizes = np.concatenate([self._sizes, np.zeros(grown, np.int64)])
            self._next = np.concatenate([self._next, np.zeros(grown, np.int64)])
        rows = np.array(row_of, dtype=np.intp)
        capacity = self._capacity
        added, rank = _rank_in_group(rows, len(self._targets))
        survives = rank >= added[rows] - capacity
        slot = (self._next[rows] + rank) % capacity
        self._next = (self._next + added) % capacity
        self._sizes = np.minimum(self._sizes + added, capacity)
        self._reserve(len(self._targets), int(self._sizes.max()), dim)
        self._data[rows[survives], slot[survives]] = features[survives]

    def _reserve(self, rows: int, slots: int, dim: int) -> None:
        """Grow the storage to at least ``rows`` x ``slots`` (each doubling, slots up to the
        capacity), keeping what it holds; features of a new dimension start afresh (``_add``
        allows that only while no gallery is held)."""
        have_rows, have_slots, have_dim = self._data.shape
        if dim != have_dim:
            self._data = np.empty((0, 0, dim), dtype=np.float32)
            have_rows = have_slots = 0
        if rows <= have_rows and slots <= have_slots:
            return
        new_rows = have_rows if rows <= have_rows else max(rows, 2 * have_rows, 8)
        new_slots = (
            have_slots
            if slots <= have_slots
            else min(self._capacity, max(slots, 2 * have_slots, 8))
        )
        data = np.zeros((new_rows, new_slots, dim), dtype=np.float32)  # finite where unused
        data[:have_rows, :have_slots] = self._data
        self._data = data

    def _drop(self, target: int) -> None:
        """Forget ``target``'s gallery; the last row in use moves into its row."""
        row = self._row.pop(target)
        last = len(self._targets) - 1
        moved = self._targets.pop()
        if row != last:
            self._data[row] = self._data[last]
            self._targets[row] = moved
            self._row[moved] = row
            self._sizes[row], self._next[row] = self._sizes[last], self._next[last]
        self._sizes, self._next = self._sizes[:last], self._next[:last]


def _rank_in_group(groups: np.ndarray, n_groups: int) -> tuple[np.ndarray, np.ndarray]:
    """(n_groups,) how many of the (N,) ``groups`` labels name each group, and (N,) the
    position of each element among those of its group, in their order (0, 1, ...)."""
    counts = np.bincount(groups, minlength=n_groups)
    order = np.argsort(groups, kind="stable")
    rank = np.empty(len(groups), np.intp)
    rank[order] = np.arange(len(groups)) - (np.cumsum(counts) - counts)[groups[order]]
    return counts, rank
