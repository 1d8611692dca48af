"""Fixtures of the simulator tests: the oracle perception with every error turned off."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
import pytest

from strawpick.geometry import Intrinsics
from strawpick.sim_eval.oracle import OraclePerception, TrueBerry
from strawpick.sim_eval.suites import OracleConfig

# camera at the arm origin looking along +y (arm), optical x = arm x, optical y = -arm z
CAMERA_TO_ARM = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1]])
INTRINSICS = Intrinsics.from_fov(640, 480, 69.0, 42.0)
#: what the exact oracle keeps: a berry under 1 % visible is still unseen
MIN_VISIBLE = 0.01


class FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, s: float) -> None:
        self.t += s


@pytest.fixture
def exact_oracle() -> OracleConfig:
    """The oracle with no noise, misses, latency, calibration error, shadow flips or identity
    switches: every error rate 0 (min_visible 0.01); a test turns one back on with replace()."""
    return OracleConfig(
        position_noise=0,
        depth_noise=0,
        size_noise=0,
        miss_rate=0,
        occlusion_miss=0,
        min_visible=MIN_VISIBLE,
        occlusion_bias=0,
        latency=0,
        calibration_error=0,
        calibration_rot=0,
        class_flip=0,
        shadow_flip=0,
        id_switch=0,
    )


OracleOf = Callable[..., OraclePerception]


@pytest.fixture
def oracle_of(exact_oracle: OracleConfig) -> OracleOf:
    """``oracle_of(truth, cfg=exact_oracle, occluders=None, seed=0)``: the oracle on the test
    camera (``CAMERA_TO_ARM``, ``INTRINSICS``) with a fake clock."""

    def build(
        truth: Sequence[TrueBerry],
        cfg: OracleConfig | None = None,
        occluders: Callable[[], list] | None = None,
        seed: int = 0,
    ) -> OraclePerception:
        rng = np.random.default_rng(seed)
        config = exact_oracle if cfg is None else cfg
        return OraclePerception(
            lambda: truth, FakeClock(), CAMERA_TO_ARM, INTRINSICS, config, rng, occluders=occluders
        )

    return build
