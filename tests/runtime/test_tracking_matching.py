"""Matching cascade order, min-cost matching ceilings, IoU cost, gallery budget."""

from dataclasses import dataclass

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from strawpick.runtime.tracking import iou_matching, linear_assignment
from strawpick.runtime.tracking.linear_assignment import INFTY_COST
from strawpick.runtime.tracking.nn_matching import NearestNeighborDistanceMetric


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
