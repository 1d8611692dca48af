"""The oracle's scene-dependent errors: the gripper hides and shades berries, shaded ripe
berries are read unripe, crossing berries swap identities."""

from dataclasses import replace

import numpy as np
import pytest

from strawpick.sim_eval.oracle import TrueBerry, covered_fractions
from strawpick.types import Box3D


def _berry(i, x, y=0.3, z=0.0, cls="ripe"):
    return TrueBerry(i, cls, Box3D([x, y, z], [0.03, 0.03, 0.035]))


def test_covered_fraction_of_an_ellipse_by_nearer_discs():
    box = np.array([[300.0, 200.0, 340.0, 240.0]])  # a 40 px circle centred at (320, 220)
    depth = np.array([0.3])
    whole = np.array([[320.0, 220.0, 30.0]])
    assert covered_fractions(box, depth, whole, np.array([0.2]))[0] == 1.0
    assert covered_fractions(box, depth, whole, np.array([0.4]))[0] == 0.0  # behind: nothing
    half = np.array([[420.0, 220.0, 100.0]])  # its edge at u = 320: the right half
    assert covered_fractions(box, depth, half, np.array([0.2]))[0] == pytest.approx(0.5, abs=0.1)
    assert covered_fractions(box, depth, np.zeros((0, 3)), np.zeros(0))[0] == 0.0


def test_the_gripper_hides_what_it_covers_and_its_shadow_turns_ripe_to_unripe(
    oracle_of, exact_oracle
):
    truth = [_berry(0, 0.0)]
    # a 20 mm sphere 10 cm in front of the berry and 6 mm to its side: about half covered
    gripper = [(np.array([0.006, 0.2, 0.0]), 0.010)]
    never = oracle_of(truth, replace(exact_oracle, shadow_flip=1.0))  # no gripper, no shadow
    assert all(never.snapshot().berries[0].cls == "ripe" for _ in range(50))
    o = oracle_of(truth, replace(exact_oracle, shadow_flip=1.0), occluders=lambda: gripper)
    shade = o._shade(*_boxes(o, truth))[0]
    assert 0.3 < shade < 0.7
    looks = [o.snapshot().berries for _ in range(2000)]
    unripe = np.mean([b[0].cls == "unripe" for b in looks])
    assert unripe == pytest.approx(shade, abs=0.04)  # flip rate = shadow_flip x shaded share
    assert all(b[0].track_id is None for b in looks if b[0].cls == "unripe")
    # a gripper in front of the whole berry hides it (below min_visible)
    hidden = oracle_of(truth, exact_oracle, occluders=lambda: [(np.array([0.0, 0.2, 0.0]), 0.02)])
    assert hidden.snapshot().berries == ()


def _boxes(o, truth):
    from strawpick.sim_eval.oracle import image_boxes

    boxes, depth, _ = image_boxes(truth, o._arm_to_cam, o._intr)
    return boxes, depth


def test_two_ripe_berries_that_cross_swap_identities(oracle_of, exact_oracle):
    truth = [_berry(0, -0.05), _berry(1, 0.05, y=0.32)]
    o = oracle_of(truth, replace(exact_oracle, id_switch=1.0))
    o.set_target(0)
    assert o.snapshot().target.box.center[0] == pytest.approx(-0.05)
    truth[0], truth[1] = _berry(0, 0.002), _berry(1, 0.0, y=0.32)  # now they overlap
    s = o.snapshot()
    assert o.switches == 1
    assert s.target.box.center[1] == pytest.approx(0.32)  # the "target" is berry 1 now
    assert s.target.box.center[0] == pytest.approx(0.0)
    s = o.snapshot()  # still overlapping: no new crossing, no new switch
    assert o.switches == 1 and s.target.box.center[1] == pytest.approx(0.32)
    # the same crossing with switches off keeps the identities
    truth2 = [_berry(0, -0.05), _berry(1, 0.05, y=0.32)]
    keep = oracle_of(truth2, exact_oracle)
    keep.set_target(0)
    keep.snapshot()
    truth2[0], truth2[1] = _berry(0, 0.002), _berry(1, 0.0, y=0.32)
    assert keep.snapshot().target.box.center[1] == pytest.approx(0.3)
    assert keep.switches == 0


def test_unripe_berries_never_swap(oracle_of, exact_oracle):
    truth = [_berry(0, -0.05), _berry(1, 0.05, y=0.32, cls="unripe")]
    o = oracle_of(truth, replace(exact_oracle, id_switch=1.0))
    o.set_target(0)
    o.snapshot()
    truth[0], truth[1] = _berry(0, 0.002), _berry(1, 0.0, y=0.32, cls="unripe")
    s = o.snapshot()
    assert o.switches == 0 and s.target.box.center[1] == pytest.approx(0.3)
