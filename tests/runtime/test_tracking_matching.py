"""Matching cascade order, min-cost matching ceilings, IoU cost, the galleries (budget, ring
buffers against a one-feature-at-a-time reference)."""

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from strawpick.runtime.tracking import iou_matching, linear_assignment
from strawpick.runtime.tracking.linear_assignment import INFTY_COST
from strawpick.runtime.tracking.nn_matching import NearestNeighborDistanceMetric, normalize_rows


@dataclass
class FakeTrack:
    time_since_update: int
    box: tuple = (0.0, 0.0, 10.0, 10.0)

    def to_xyxy(self):
        return np.array(self.box)


def test_cascade_gives_a_detection_to_the_most_recently_seen_track():
    # track 0 missed 2 frames and fits detection 0 perfectly; track 1 missed 1 frame, fits worse
    tracks = [FakeTrack(2), FakeTrack(1)]
    cost_table = np.array([[0.0], [0.15]])
    levels = []

    def distance(ts, track_idx, det_idx):
        levels.append([ts[k].time_since_update for k in track_idx])
        return cost_table[np.ix_(track_idx, det_idx)]

    matches, unmatched_tracks, unmatched_dets = linear_assignment.matching_cascade(
        distance, 0.2, 30, tracks, [0, 1], [0]
    )
    assert matches == [(1, 0)]
    assert unmatched_tracks == [0] and unmatched_dets == []
    assert levels == [[1]]  # the level of age 2 never ran: no detection was left


def test_cascade_matches_older_tracks_with_what_is_left():
    tracks = [FakeTrack(3), FakeTrack(1)]
    cost_table = np.array([[0.1, 0.0], [0.0, 0.1]])
    matches, _, _ = linear_assignment.matching_cascade(
        lambda ts, ti, di: cost_table[np.ix_(ti, di)], 0.2, 30, tracks, [0, 1], [0, 1]
    )
    assert sorted(matches) == [(0, 1), (1, 0)]


def test_min_cost_matching_respects_the_ceiling():
    tracks = [FakeTrack(1), FakeTrack(1)]
    cost = np.array([[0.1, 0.9], [0.9, 0.5]])
    matches, ut, ud = linear_assignment.min_cost_matching(
        lambda ts, ti, di: cost[np.ix_(ti, di)], 0.3, tracks, [0, 1], [0, 1]
    )
    assert matches == [(0, 0)] and ut == [1] and ud == [1]


def test_iou_cost_forbids_stale_tracks():
    tracks = [FakeTrack(1), FakeTrack(2)]
    boxes = np.array([[0.0, 0.0, 10.0, 10.0], [5.0, 0.0, 15.0, 10.0]])
    cost = iou_matching.iou_cost(tracks, boxes, [0, 1], [0, 1])
    np.testing.assert_allclose(cost[0], [0.0, 1 - 50 / 150])
    assert np.all(cost[1] == INFTY_COST)


@given(st.integers(1, 20), st.integers(1, 60))
def test_gallery_keeps_the_newest_budget_features(budget, n):
    metric = NearestNeighborDistanceMetric(0.2, budget)
    feats = np.eye(64)[:n]
    for i in range(n):  # one feature per frame
        metric.partial_fit(feats[i : i + 1], [7], [7])
    assert metric.gallery_size(7) == min(n, budget)
    kept = metric.galleries[7].samples()
    assert {int(np.argmax(f)) for f in kept} == set(range(max(0, n - budget), n))


def test_gallery_distance_is_nearest_neighbour_cosine():
    metric = NearestNeighborDistanceMetric(0.2, 10)
    metric.partial_fit(np.array([[1.0, 0.0], [0.0, 1.0]]), [1, 1], [1, 2])
    metric.partial_fit(np.array([[0.0, 1.0]]), [2], [1, 2])
    q = np.array([[1.0, 0.0], [np.sqrt(0.5), np.sqrt(0.5)]])
    d = metric.distance(q, [1, 2, 3])
    np.testing.assert_allclose(d[0], [0.0, 1 - np.sqrt(0.5)])
    np.testing.assert_allclose(d[1], [1.0, 1 - np.sqrt(0.5)])
    np.testing.assert_allclose(d[2], [1.0, 1.0])  # no gallery


def test_inactive_galleries_are_dropped():
    metric = NearestNeighborDistanceMetric(0.2, 10)
    metric.partial_fit(np.eye(3)[:2], [1, 2], [1, 2])
    metric.partial_fit(np.zeros((0, 3)), [], [2])
    assert set(metric.galleries) == {2}


class ReferenceMetric:
    """The galleries one feature at a time, in plain Python: a list of slots per track written
    round-robin (the semantics the stacked ring buffers must reproduce), distances in float64."""

    def __init__(self, capacity):
        self.capacity = capacity
        self.galleries = {}  # track id -> [slots, next slot]

    def partial_fit(self, features, targets, active):
        for feature, target in zip(np.asarray(features, np.float32), targets, strict=True):
            slots, nxt = self.galleries.setdefault(target, [[], 0])
            if len(slots) < self.capacity:
                slots.append(feature)
            else:
                slots[nxt] = feature
            self.galleries[target][1] = (nxt + 1) % self.capacity
        for target in [t for t in self.galleries if t not in set(active)]:
            del self.galleries[target]

    def distance(self, features, targets, candidates):
        cost = np.ones((len(targets), len(features)))
        for i, target in enumerate(targets):
            if target in self.galleries:
                samples = np.array(self.galleries[target][0], np.float64)
                nearest = 1.0 - (np.asarray(features, np.float64) @ samples.T).max(axis=1)
                cost[i] = np.where(candidates[i], nearest, 1.0)
        return cost


@settings(max_examples=60, deadline=None)
@given(
    budget=st.sampled_from([1, 2, 3, 7, 40, None]),
    frames=st.lists(
        st.tuples(
            st.lists(st.integers(1, 20), max_size=12),  # targets fitted (repeats: one call)
            st.sets(st.integers(1, 20)),  # the tracks still active
            st.lists(st.integers(1, 24), max_size=10),  # targets asked (unknown, repeated)
        ),
        min_size=1,
        max_size=30,
    ),
    seed=st.integers(0, 2**16),
)
def test_stacked_galleries_equal_the_one_feature_at_a_time_reference(budget, frames, seed):
    rng = np.random.default_rng(seed)
    metric = NearestNeighborDistanceMetric(0.2, budget, max_unbudgeted=5)
    reference = ReferenceMetric(budget or 5)
    for fitted, active, asked in frames:
        features = normalize_rows(rng.normal(size=(len(fitted), 8)))
        metric.partial_fit(features, fitted, active)
        reference.partial_fit(features, fitted, active)
        queries = normalize_rows(rng.normal(size=(int(rng.integers(0, 6)), 8)))
        gate = rng.random((len(asked), len(queries))) < 0.6
        np.testing.assert_allclose(
            metric.distance(queries, asked, gate),
            reference.distance(queries, asked, gate),
            atol=1e-6,
        )
        np.testing.assert_allclose(
            metric.distance(queries, asked),
            reference.distance(queries, asked, np.ones_like(gate)),
            atol=1e-6,
        )
        assert metric.n_galleries == len(reference.galleries)
        assert set(metric.galleries) == set(reference.galleries)
        for target, gallery in metric.galleries.items():
            slots = np.array(reference.galleries[target][0])
            assert gallery.size == metric.gallery_size(target) == len(slots)
            np.testing.assert_array_equal(gallery.samples(), slots)


def test_features_of_another_dimension_need_an_empty_metric():
    metric = NearestNeighborDistanceMetric(0.2, 10)
    metric.partial_fit(np.eye(4)[:2], [1, 2], [1, 2])
    with pytest.raises(ValueError, match="dimension 3, galleries hold D = 4"):
        metric.partial_fit(np.eye(3)[:1], [1], [1, 2])
    metric.partial_fit(np.zeros((0, 4)), [], [])  # every gallery dropped: a new D may start
    metric.partial_fit(np.eye(3)[:1], [5], [5])
    np.testing.assert_allclose(metric.distance(np.eye(3), [5]), [[0.0, 1.0, 1.0]])


def test_galleries_are_read_only_views():
    metric = NearestNeighborDistanceMetric(0.2, 10)
    metric.partial_fit(np.eye(2), [1, 1], [1])
    samples = metric.galleries[1].samples()
    with pytest.raises(ValueError, match="read-only"):
        samples[:] = 0.0
    np.testing.assert_array_equal(metric.galleries[1].samples(), np.eye(2))
