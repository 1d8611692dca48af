"""NMS without torch: the darknet greedy rule, per class, and DIoU."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from strawpick.geometry import iou_matrix_xyxy
from strawpick.runtime.nms import nms


def _random_boxes(rng, n):
    xy = rng.uniform(0, 100, (n, 2))
    wh = rng.uniform(5, 40, (n, 2))
    return np.concatenate([xy, xy + wh], 1), rng.random(n), rng.integers(0, 2, n)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10**6), n=st.integers(0, 40), thr=st.floats(0.1, 0.9))
def test_kept_boxes_satisfy_the_greedy_invariants(seed, n, thr):
    boxes, scores, classes = _random_boxes(np.random.default_rng(seed), n)
    keep = nms(boxes, scores, classes, thr)
    assert np.all(np.diff(scores[keep]) <= 0)
    iou = iou_matrix_xyxy(boxes, boxes)
    for c in np.unique(classes):
        kept_c = keep[classes[keep] == c]
        # no two kept boxes of one class overlap more than the threshold
        sub = iou[np.ix_(kept_c, kept_c)] - np.eye(len(kept_c)) * 2
        assert np.all(sub <= thr)
        # every dropped box overlaps a kept box of its class with a higher score
        for i in np.setdiff1d(np.flatnonzero(classes == c), kept_c):
            assert np.any((iou[i, kept_c] > thr) & (scores[kept_c] >= scores[i]))


def test_classes_do_not_suppress_each_other_unless_agnostic():
    boxes = np.array([[0, 0, 10, 10], [0, 0, 10, 10.5]], float)
    scores = np.array([0.9, 0.8])
    assert sorted(nms(boxes, scores, np.array([0, 1]), 0.5).tolist()) == [0, 1]
    assert nms(boxes, scores, None, 0.5).tolist() == [0]


def test_diou_keeps_distant_centres_that_iou_would_drop():
    # Equal IoU, but DIoU subtracts the centre-distance penalty.
    boxes = np.array([[0, 0, 20, 20], [8, 0, 28, 20]], float)
    scores = np.array([0.9, 0.8])
    iou = iou_matrix_xyxy(boxes[:1], boxes[1:])[0, 0]
    assert nms(boxes, scores, None, iou - 0.01, "greedy").tolist() == [0]
    assert nms(boxes, scores, None, iou - 0.01, "diou", beta=0.6).tolist() == [0, 1]


def test_max_detections_and_empty():
    boxes, scores, classes = _random_boxes(np.random.default_rng(1), 50)
    assert len(nms(boxes, scores, classes, 0.99, max_detections=7)) == 7
    assert nms(np.zeros((0, 4)), np.zeros(0), np.zeros(0, int), 0.5).shape == (0,)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10**6), cap=st.integers(1, 20))
def test_the_cap_keeps_the_same_first_boxes(seed, cap):
    boxes, scores, classes = _random_boxes(np.random.default_rng(seed), 60)
    full = nms(boxes, scores, classes, 0.3)
    assert nms(boxes, scores, classes, 0.3, max_detections=cap).tolist() == full[:cap].tolist()
