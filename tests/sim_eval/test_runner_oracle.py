"""Oracle perception: ground truth through the noise, miss, occlusion and latency model."""

from dataclasses import replace

import numpy as np
import pytest

from strawpick.runtime.hardware import PerceptionSource
from strawpick.sim_eval.oracle import TrueBerry, visible_fractions
from strawpick.sim_eval.suites import OracleConfig
from strawpick.types import Box3D


def _berry(i, x, y, z, cls="ripe", hidden=False):
    return TrueBerry(i, cls, Box3D([x, y, z], [0.03, 0.03, 0.035]), hidden)


def test_exact_oracle_returns_ground_truth_and_the_target(oracle_of):
    truth = [_berry(0, 0.0, 0.3, 0.0), _berry(1, 0.06, 0.3, 0.0, "unripe")]
    o = oracle_of(truth)
    assert isinstance(o, PerceptionSource)
    o.set_target(0)
    s = o.snapshot()
    assert s.target is not None and s.target.track_id == 0 and not s.target_stale
    np.testing.assert_allclose(s.target.box.center, [0.0, 0.3, 0.0], atol=1e-9)
    assert [b.cls for b in s.obstacles] == ["unripe"] and s.obstacles[0].track_id is None
    x1, y1, x2, y2 = s.target.box_xyxy
    assert x1 < 320 < x2 and y1 < 240 < y2


def test_hidden_target_goes_stale_and_keeps_its_last_position(oracle_of):
    truth = [_berry(0, 0.0, 0.3, 0.0)]
    o = oracle_of(truth)
    o.set_target(0)
    first = o.snapshot().target
    truth[0] = replace(truth[0], box=Box3D([0.02, 0.3, 0.01], [0.03, 0.03, 0.035]), hidden=True)
    s = o.snapshot()
    assert s.target_stale and s.target is first and s.berries == ()


def test_a_berry_behind_another_is_occluded_and_missed(oracle_of, exact_oracle):
    front, back = _berry(1, 0.0, 0.25, 0.0, "unripe"), _berry(0, 0.0, 0.32, 0.0)
    o = oracle_of([front, back], replace(exact_oracle, min_visible=0.3))
    o.set_target(0)
    s = o.snapshot()
    assert s.target is None and len(s.berries) == 1
    boxes = np.array([[300, 220, 340, 260], [0, 0, 20, 20], [310, 220, 350, 260.0]])
    vis, occ = visible_fractions(boxes, np.array([0.3, 0.3, 0.4]), o._intr)
    assert vis[0] == 1.0 and vis[1] == 1.0 and 0.0 < vis[2] < 0.5 and occ[2] == 0.3


def test_latency_advances_the_clock_and_the_noise_is_seeded(oracle_of):
    truth = [_berry(0, 0.0, 0.3, 0.0)]
    cfg = OracleConfig(miss_rate=0, latency=0.1)
    a, b = oracle_of(truth, cfg, seed=3), oracle_of(truth, cfg, seed=3)
    a.set_target(0), b.set_target(0)
    sa, sb = a.snapshot(), b.snapshot()
    assert a._clock.now() == pytest.approx(0.1) and sa.timestamp == 0.0
    np.testing.assert_array_equal(sa.target.box.center, sb.target.box.center)
    assert 0 < np.linalg.norm(sa.target.box.center - [0, 0.3, 0]) < 0.02
    assert 0 < a.calibration_error < 0.02
