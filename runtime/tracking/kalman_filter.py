"""Constant-velocity Kalman filter on Deep SORT's box state, through filterpy.

State (8,): ``x, y, a, h, vx, vy, va, vh`` where ``(x, y)`` is the box centre in pixels, ``a``
the aspect ratio width / height and ``h`` the height in pixels; one step is one frame.
Measurement (4,): ``x, y, a, h``. Noise is scaled by the box height as in deep_sort:
``std_weight_position * h`` and ``std_weight_velocity * h``.

The filter holds only matrices and noise weights; state goes in and comes back
(``predict(mean, covariance) -> mean, covariance``). The single-track prediction and correction
are filterpy's (:func:`filterpy.kalman.predict`, :func:`filterpy.kalman.update`). The tracker
steps every track at once through the ``*_batch`` methods: the same equations on stacked
``(T, 8)`` means and ``(T, 8, 8)`` covariances in numpy (tests hold them equal to filterpy's),
because forty filterpy calls per frame alone would take most of the tracker's 2 ms budget.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from filterpy.kalman import predict as _filterpy_predict
from filterpy.kalman import update as _filterpy_update

#: The 0.95 quantile of the chi-square distribution with N degrees of freedom (deep_sort's
#: table, from scipy.stats.chi2.ppf(0.95, N)); the Mahalanobis gate of the tracker.
CHI2INV95: dict[int, float] = {
    1: 3.8415,
    2: 5.9915,
    3: 7.8147,
    4: 9.4877,
    5: 11.070,
    6: 12.592,
    7: 14.067,
    8: 15.507,
    9: 16.919,
}


class KalmanFilter:
    """Constant-velocity model on ``(x, y, a, h)`` boxes with height-scaled noise.

    std_weight_position: position noise per pixel of height (deep_sort: 1/20).
    std_weight_velocity: velocity noise per pixel of height per frame (deep_sort: 1/160).
    """

    ndim = 4

    def __init__(
        self, std_weight_position: float = 1.0 / 20, std_weight_velocity: float = 1.0 / 160
    ) -> None:
        if std_weight_position <= 0 or std_weight_velocity <= 0:
            raise ValueError(
                f"KalmanFilter: noise weights must be positive, got position "
                f"{std_weight_position}, velocity {std_weight_velocity}"
            )
        self.std_weight_position = float(std_weight_position)
        self.std_weight_velocity = float(std_weight_velocity)
        self.motion_mat = np.eye(2 * self.ndim)
        self.motion_mat[: self.ndim, self.ndim :] = np.eye(self.ndim)  # dt = 1 frame
        self.update_mat = np.eye(self.ndim, 2 * self.ndim)

    # --- noise ----------------------------------------------------------------------------

    def process_noise(self, mean: np.ndarray) -> np.ndarray:
        """(8, 8) Q for a prediction step from ``mean`` (8,)."""
        h = mean[3]
        wp, wv = self.std_weight_position * h, self.std_weight_velocity * h
        return np.diag(np.square([wp, wp, 1e-2, wp, wv, wv, 1e-5, wv]))

    def measurement_noise(self, mean: np.ndarray) -> np.ndarray:
        """(4, 4) R for a measurement of the box whose state is ``mean`` (8,)."""
        wp = self.std_weight_position * mean[3]
        return np.diag(np.square([wp, wp, 1e-1, wp]))

    # --- the filter -----------------------------------------------------------------------

    def initiate(self, measurement: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A new track from one ``(x, y, a, h)`` measurement -> mean (8,), covariance (8, 8).

        Velocities start at zero with a large uncertainty.
        """
        z = np.asarray(measurement, dtype=np.float64).reshape(self.ndim)
        mean = np.r_[z, np.zeros(self.ndim)]
        h = z[3]
        wp, wv = 2 * self.std_weight_position * h, 10 * self.std_weight_velocity * h
        covariance = np.diag(np.square([wp, wp, 1e-2, wp, wv, wv, 1e-5, wv]))
        return mean, covariance

    def predict(self, mean: np.ndarray, covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One frame ahead: mean (8,), covariance (8, 8) -> predicted mean, covariance."""
        x, p = _filterpy_predict(mean, covariance, self.motion_mat, self.process_noise(mean))
        return np.asarray(x, dtype=np.float64).reshape(-1), np.asarray(p, dtype=np.float64)

    def project(self, mean: np.ndarray, covariance: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state in measurement space: mean (4,), innovation covariance S (4, 4)."""
        h = self.update_mat
        return h @ mean, h @ covariance @ h.T + self.measurement_noise(mean)

    def update(
        self, mean: np.ndarray, covariance: np.ndarray, measurement: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Correct the state with one ``(x, y, a, h)`` measurement -> mean (8,), cov (8, 8)."""
        z = np.asarray(measurement, dtype=np.float64).reshape(self.ndim)
        x, p = _filterpy_update(mean, covariance, z, self.measurement_noise(mean), self.update_mat)
        return np.asarray(x, dtype=np.float64).reshape(-1), np.asarray(p, dtype=np.float64)

    def gating_distance(
        self,
        mean: np.ndarray,
        covariance: np.ndarray,
        measurements: np.ndarray,
        only_position: bool = False,
    ) -> np.ndarray:
        """Squared Mahalanobis distance of (M, 4) ``(x, y, a, h)`` measurements -> (M,).

        With ``only_position`` only the centre ``(x, y)`` counts (2 degrees of freedom, gate
        ``CHI2INV95[2]``); otherwise all four (gate ``CHI2INV95[4]``).
        """
        proj_mean, proj_cov = self.project(mean, covariance)
        z = np.asarray(measurements, dtype=np.float64).reshape(-1, self.ndim)
        if only_position:
            proj_mean, proj_cov, z = proj_mean[:2], proj_cov[:2, :2], z[:, :2]
        chol = np.linalg.cholesky(proj_cov)
        d = z - proj_mean
        w = scipy.linalg.solve_triangular(chol, d.T, lower=True, check_finite=False)
        return np.sum(w * w, axis=0)

    # --- every track at once --------------------------------------------------------------

    def _noise_std(self, heights: np.ndarray, position: float, velocity: float) -> np.ndarray:
        """(T, 8) standard deviations scaled by each track's height (T,)."""
        wp, wv = position * heights, velocity * heights
        ones = np.ones_like(heights)
        return np.stack([wp, wp, 1e-2 * ones, wp, wv, wv, 1e-5 * ones, wv], axis=1)

    def predict_batch(
        self, means: np.ndarray, covariances: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict` for (T, 8) means and (T, 8, 8) covariances at once."""
        std = self._noise_std(means[:, 3], self.std_weight_position, self.std_weight_velocity)
        f = self.motion_mat
        new_means = means @ f.T
        new_covs = f @ covariances @ f.T
        idx = np.arange(8)
        new_covs[:, idx, idx] += std**2
        return new_means, new_covs

    def project_batch(
        self, means: np.ndarray, covariances: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`project` for T tracks: (T, 4) means, (T, 4, 4) innovation covariances."""
        wp = self.std_weight_position * means[:, 3]
        r = np.stack([wp, wp, np.full_like(wp, 1e-1), wp], axis=1) ** 2
        s = covariances[:, :4, :4].copy()
        idx = np.arange(4)
        s[:, idx, idx] += r
        return means[:, :4], s

    def update_batch(
        self, means: np.ndarray, covariances: np.ndarray, measurements: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update` of T tracks with their (T, 4) measurements at once."""
        proj_mean, s = self.project_batch(means, covariances)
        s_inv = np.linalg.inv(s)
        gain = covariances[:, :, :4] @ s_inv  # (T, 8, 4): P H^T S^-1
        innovation = np.asarray(measurements, dtype=np.float64) - proj_mean
        new_means = means + np.einsum("tij,tj->ti", gain, innovation)
        new_covs = covariances - gain @ s @ gain.transpose(0, 2, 1)
        return new_means, 0.5 * (new_covs + new_covs.transpose(0, 2, 1))

    def gating_distance_batch(
        self, means: np.ndarray, covariances: np.ndarray, measurements: np.ndarray
    ) -> np.ndarray:
        """(T, M) squared Mahalanobis distances of (M, 4) measurements to T tracks (4 dof)."""
        proj_mean, s = self.project_batch(means, covariances)
        z = np.asarray(measurements, dtype=np.float64).reshape(-1, self.ndim)
        d = z[None, :, :] - proj_mean[:, None, :]  # (T, M, 4)
        terms = (d @ np.linalg.inv(s)) * d
        # summed left to right, as np.sum(terms, axis=2) does, at a quarter of its cost (a
        # numpy reduction over a length-4 inner axis is mostly per-element overhead)
        return terms[..., 0] + terms[..., 1] + terms[..., 2] + terms[..., 3]
