"""The Kalman filter against hand-computed values, and the Mahalanobis gate."""

import numpy as np
import pytest

from strawpick.runtime.tracking.kalman_filter import CHI2INV95, KalmanFilter

Z0 = np.array([100.0, 50.0, 0.5, 40.0])  # x, y, a, h


def test_initiate_uses_height_scaled_uncertainty():
    mean, cov = KalmanFilter().initiate(Z0)
    np.testing.assert_allclose(mean, [100, 50, 0.5, 40, 0, 0, 0, 0])
    # 2 * h / 20 = 4 px for positions, 10 * h / 160 = 2.5 px/frame for velocities
    np.testing.assert_allclose(np.diag(cov), [16, 16, 1e-4, 16, 6.25, 6.25, 1e-10, 6.25])


def test_predict_matches_hand_computation():
    kf = KalmanFilter()
    mean, cov = kf.initiate(Z0)
    mean = mean.copy()
    mean[4] = 3.0  # vx = 3 px per frame
    pm, pc = kf.predict(mean, cov)
    np.testing.assert_allclose(pm[:4], [103, 50, 0.5, 40])
    # P' = F P F^T + Q with Q_xx = (h/20)^2 = 4, Q_vx = (h/160)^2 = 0.0625
    assert pc[0, 0] == pytest.approx(16 + 6.25 + 4)
    assert pc[0, 4] == pytest.approx(6.25)
    assert pc[4, 4] == pytest.approx(6.25 + 0.0625)


def test_update_matches_hand_computation():
    kf = KalmanFilter()
    mean, cov = kf.predict(*kf.initiate(Z0))
    um, uc = kf.update(mean, cov, [104.0, 50.0, 0.5, 40.0])
    # S_xx = 26.25 + R_xx (= (40/20)^2 = 4) = 30.25; K_x = 26.25 / 30.25, K_vx = 6.25 / 30.25
    assert um[0] == pytest.approx(100 + 4 * 26.25 / 30.25)
    assert um[4] == pytest.approx(4 * 6.25 / 30.25)
    assert uc[0, 0] == pytest.approx(26.25 * 4 / 30.25)
    np.testing.assert_allclose(um[[1, 2, 3, 5, 6, 7]], [50, 0.5, 40, 0, 0, 0], atol=1e-12)


def test_state_goes_in_and_comes_back_unchanged():
    kf = KalmanFilter()
    mean, cov = kf.initiate(Z0)
    m0, c0 = mean.copy(), cov.copy()
    kf.update(*kf.predict(mean, cov), Z0 + 1)
    np.testing.assert_array_equal(mean, m0)
    np.testing.assert_array_equal(cov, c0)


def test_gating_distance_and_threshold():
    kf = KalmanFilter()
    mean, cov = kf.predict(*kf.initiate(Z0))
    s_xx = 30.25  # projected variance in x (see above)
    edge = np.sqrt(CHI2INV95[4] * s_xx)
    z = np.array([Z0 + [4, 0, 0, 0], Z0 + [edge - 0.01, 0, 0, 0], Z0 + [edge + 0.01, 0, 0, 0]])
    d2 = kf.gating_distance(mean, cov, z)
    assert d2[0] == pytest.approx(16 / s_xx)
    assert d2[1] < CHI2INV95[4] < d2[2]
    assert CHI2INV95[4] == 9.4877


def test_only_position_gate_ignores_size():
    kf = KalmanFilter()
    mean, cov = kf.predict(*kf.initiate(Z0))
    z = (Z0 + [0, 0, 0, 30])[None]
    assert kf.gating_distance(mean, cov, z, only_position=True)[0] == pytest.approx(0)
    assert kf.gating_distance(mean, cov, z)[0] > CHI2INV95[4]


def test_bad_noise_weights_are_refused():
    with pytest.raises(ValueError, match="velocity -1"):
        KalmanFilter(std_weight_velocity=-1)


def test_batch_methods_equal_filterpy_one_track_at_a_time():
    kf = KalmanFilter(1 / 20, 1 / 10)
    rng = np.random.default_rng(0)
    states = []
    for _ in range(5):
        z = np.array([rng.uniform(0, 600), rng.uniform(0, 400), rng.uniform(0.5, 1), 40])
        mean, cov = kf.initiate(z)
        mean, cov = kf.update(*kf.predict(mean, cov), z + rng.normal(size=4) * [3, 3, 0.01, 1])
        states.append(kf.predict(mean, cov))
    means = np.stack([m for m, _ in states])
    covs = np.stack([c for _, c in states])
    pm, pc = kf.predict_batch(means, covs)
    z = means[:, :4] + rng.normal(size=(5, 4)) * [5, 5, 0.02, 2]
    um, uc = kf.update_batch(means, covs, z)
    d2 = kf.gating_distance_batch(means, covs, z)
    for i, (m, c) in enumerate(states):
        np.testing.assert_allclose(pm[i], kf.predict(m, c)[0], rtol=1e-12)
        np.testing.assert_allclose(pc[i], kf.predict(m, c)[1], rtol=1e-12)
        np.testing.assert_allclose(um[i], kf.update(m, c, z[i])[0], rtol=1e-9)
        np.testing.assert_allclose(uc[i], kf.update(m, c, z[i])[1], rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(d2[i], kf.gating_distance(m, c, z), rtol=1e-9)
