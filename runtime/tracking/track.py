"""One tracked berry: its Kalman state, its life cycle and its pending appearance features."""

from __future__ import annotations

from enum import Enum

import numpy as np

from strawpick.runtime.tracking.kalman_filter import KalmanFilter


class TrackState(Enum):
    """Tentative until ``n_init`` consecutive hits, then confirmed; deleted when lost."""

    TENTATIVE = 1
    CONFIRMED = 2
    DELETED = 3


class Track:
    """A track with state ``mean`` (8,) and ``covariance`` (8, 8) (see :mod:`kalman_filter`).

    hits: matched frames. age: frames since creation. time_since_update: frames since the last
    match (0 right after an update, 1 after the next predict). features: the appearance features
    of matches not yet moved into the gallery (one per match, cleared by the tracker).
    detection_index: index of this frame's matched detection in the caller's Detections (-1 if
    unmatched this frame).
    """

    def __init__(
        self,
        mean: np.ndarray,
        covariance: np.ndarray,
        track_id: int,
        n_init: int,
        max_age: int,
        feature: np.ndarray | None,
        cls: int,
        score: float,
        detection_index: int,
    ) -> None:
        self.mean, self.covariance = mean, covariance
        self.track_id = track_id
        self.hits, self.age, self.time_since_update = 1, 1, 0
        self.state = TrackState.TENTATIVE if n_init > 1 else TrackState.CONFIRMED
        self.features: list[np.ndarray] = [] if feature is None else [feature]
        self.cls, self.score, self.detection_index = cls, score, detection_index
        self._n_init, self._max_age = n_init, max_age
        # The filter state right after the last real observation, and that observation: what
        # the observation-centric re-update restarts from after a gap.
        self.last_observation = mean[:4].copy()
        self._observed_state = (mean.copy(), covariance.copy())

    def to_xyxy(self) -> np.ndarray:
        """(4,) the filtered box, x1 y1 x2 y2 pixels."""
        x, y, a, h = self.mean[:4]
        w = a * h
        return np.array([x - w / 2, y - h / 2, x + w / 2, y + h / 2])

    def predict(self, kf: KalmanFilter) -> None:
        """Propagate the state one frame."""
        self.set_predicted(*kf.predict(self.mean, self.covariance))

    def set_predicted(self, mean: np.ndarray, covariance: np.ndarray) -> None:
        """Take the state predicted one frame ahead (by the tracker, for all tracks at once)."""
        self.mean, self.covariance = mean, covariance
        self.age += 1
        self.time_since_update += 1
        self.detection_index = -1

    def update(
        self,
        kf: KalmanFilter,
        measurement_xyah: np.ndarray,
        feature: np.ndarray | None,
        score: float,
        detection_index: int,
        reupdate_after_gap: bool,
    ) -> None:
        """Correct with a matched detection ``(x, y, a, h)`` and queue its feature.

        With ``reupdate_after_gap`` and a gap of ``g > 1`` frames since the last observation,
        the state is rebuilt OC-SORT style: from the state at the last observation, ``g``
        predict/update steps along virtual observations interpolated linearly between the last
        and this observation, so the drift accumulated while unobserved (a swinging berry's
        velocity reverses while it is hidden) does not survive into the new state.
        """
        z = np.asarray(measurement_xyah, dtype=np.float64)
        gap = self.time_since_update
        if reupdate_after_gap and gap > 1:
            mean, cov = self._observed_state
            for step in range(1, gap + 1):
                mean, cov = kf.predict(mean, cov)
                virtual = self.last_observation + (z - self.last_observation) * (step / gap)
                mean, cov = kf.update(mean, cov, virtual)
        else:
            mean, cov = kf.update(self.mean, self.covariance, z)
        self.set_updated(mean, cov, z, feature, score, detection_index)

    def set_updated(
        self,
        mean: np.ndarray,
        covariance: np.ndarray,
        measurement_xyah: np.ndarray,
        feature: np.ndarray | None,
        score: float,
        detection_index: int,
    ) -> None:
        """Take the state corrected by ``measurement_xyah`` (4,) and count the hit."""
        self.mean, self.covariance = mean, covariance
        z = np.asarray(measurement_xyah, dtype=np.float64)
        self.last_observation = z.copy()
        self._observed_state = (mean, covariance)  # never changed in place
        if feature is not None:
            self.features.append(feature)
        self.score, self.detection_index = score, detection_index
        self.hits += 1
        self.time_since_update = 0
        if self.state == TrackState.TENTATIVE and self.hits >= self._n_init:
            self.state = TrackState.CONFIRMED

    def mark_missed(self) -> None:
        """No detection this frame: a tentative track dies, a confirmed one after max_age."""
        if self.state == TrackState.TENTATIVE or self.time_since_update > self._max_age:
            self.state = TrackState.DELETED

    def is_tentative(self) -> bool:
        return self.state == TrackState.TENTATIVE

    def is_confirmed(self) -> bool:
        return self.state == TrackState.CONFIRMED

    def is_deleted(self) -> bool:
        return self.state == TrackState.DELETED
