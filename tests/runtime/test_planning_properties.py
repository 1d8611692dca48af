"""Invariants of the separation planner (hypothesis)."""

import math
from dataclasses import replace

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from strawpick.runtime.picking_config import GripperConfig, PlannerConfig
from strawpick.runtime.planning.drag import drag_direction, obstacle_angles
from strawpick.runtime.planning.groups import group_by_height
from strawpick.runtime.planning.push import plan_stage1
from strawpick.runtime.planning.stages import plan_scene
from strawpick.types import Box3D

G, P = GripperConfig(), PlannerConfig()
R_RISK = G.r_gri + P.delta
TARGET = Box3D([0.30, 0.05, 0.20], [0.03, 0.03, 0.04])

offsets = st.lists(
    st.tuples(st.floats(0.0, 2 * math.pi), st.floats(0.002, 0.05)), min_size=1, max_size=7
)


def to_xy(polar):
    return np.array([[d * math.cos(a), d * math.sin(a)] for a, d in polar])


def angular_distance(a, b):
    d = abs(a - b) % (2 * math.pi)
    return min(d, 2 * math.pi - d)


@given(offsets)
def test_drag_direction_bisects_the_largest_gap(polar):
    xy = to_xy(polar)
    d = drag_direction(xy, np.array([1.0, 0.0]))
    assert math.isclose(float(np.hypot(*d.unit)), 1.0, rel_tol=1e-9)
    angles = obstacle_angles(xy)
    heading = math.atan2(d.unit[1], d.unit[0])
    # no obstacle lies closer in angle than half the entrance, and the entrance is the largest
    nearest = min(angular_distance(heading, a) for a in angles)
    assert nearest >= d.theta_max / 2 - 1e-9
    sorted_angles = np.sort(angles)
    gaps = np.diff(np.concatenate([sorted_angles, [sorted_angles[0] + 2 * math.pi]]))
    assert d.theta_max >= gaps.max() - 1e-9


boxes = st.lists(
    st.tuples(
        st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(0.10, 0.27), st.floats(0.01, 0.04)
    ),
    max_size=8,
)


def to_boxes(specs):
    return [Box3D([0.30 + dx, 0.05 + dy, z], [s, s, s]) for dx, dy, z, s in specs]


@settings(max_examples=150)
@given(boxes)
def test_drag_never_exceeds_k_r_gri_and_points_chain_upwards(specs):
    for planner in (P, replace(P, obstacle_extent=True)):
        check_rounds(plan_scene(TARGET, to_boxes(specs), G, planner))


def check_rounds(plan):
    for rnd, k in [(r, P.k_central) for r in plan.stage2] + [(r, P.k_top) for r in plan.stage3]:
        assert float(np.hypot(*rnd.drag)) <= k * G.r_gri + 1e-12
        assert rnd.A[2] <= rnd.C[2] == rnd.D[2]
        assert np.allclose(rnd.A[:2], TARGET.center[:2]) and np.allclose(rnd.D[:2], rnd.A[:2])
    heights = [r.A[2] for r in plan.stage2]
    assert heights == sorted(heights)


@given(boxes)
def test_an_isolated_target_is_never_pushed_or_dragged(specs):
    # keep only obstacles outside every risk circle: the target is isolated in every layer
    far = [b for b in to_boxes(specs) if np.hypot(*(b.center[:2] - TARGET.center[:2])) >= R_RISK]
    plan = plan_scene(TARGET, far, G, P)
    assert plan.stage1.mode in ("direct", "isolated") and plan.stage1.push is None
    assert plan.stage2 == () and plan.stage3 == ()
    assert plan_stage1(TARGET, [], G, P).mode == "isolated"


@given(st.lists(st.floats(0.0, 0.1), max_size=12), st.floats(0.001, 0.03))
def test_groups_partition_in_height_order(low_z, threshold):
    low = np.array(low_z)
    groups = group_by_height(low, threshold)
    flat = [i for g in groups for i in g]
    assert sorted(flat) == list(range(len(low)))
    assert [low[i] for i in flat] == sorted(low)
    for g in groups:  # inside a group each obstacle is within the threshold of the one below
        assert all(low[b] - low[a] < threshold for a, b in zip(g, g[1:], strict=False))
    for lower, upper in zip(groups, groups[1:], strict=False):
        assert low[upper[0]] - low[lower[-1]] >= threshold
