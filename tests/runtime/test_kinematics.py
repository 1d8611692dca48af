import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from strawpick.runtime.control.kinematics import (
    ScaraConfig,
    Unreachable,
    forward,
    inverse,
    inverse_all,
    jacobian,
)

CFG = ScaraConfig()


def test_forward_known_poses():
    assert np.allclose(forward(CFG, [0.0, 0.0, 0.1]), [0.45, 0.0, 0.1])
    assert np.allclose(forward(CFG, [np.pi / 2, -np.pi / 2, 0.2]), [0.20, 0.25, 0.2])


@given(st.floats(-2.5, 2.5), st.floats(0.05, 2.5), st.floats(0.0, 0.45))
def test_fk_ik_round_trip(t1, t2, z):
    q = np.array([t1, t2, z])
    p = forward(CFG, q)
    solutions = inverse_all(CFG, p)
    assert solutions, p
    for s in solutions:
        assert np.allclose(forward(CFG, s), p, atol=1e-9)
    assert np.allclose(inverse(CFG, p, near=q), q, atol=1e-6)


def test_both_elbows_and_the_stretched_singularity():
    p = forward(CFG, [0.3, 1.0, 0.1])
    sols = inverse_all(CFG, p)
    assert len(sols) == 2 and sols[0][1] > 0 > sols[1][1]
    stretched = inverse_all(CFG, [0.45, 0.0, 0.0])
    assert len(stretched) == 1 and abs(stretched[0][1]) < 1e-9


def test_unreachable_is_refused_with_the_reason():
    with pytest.raises(Unreachable, match="horizontal reach 0.5000 m outside"):
        inverse(CFG, [0.5, 0.0, 0.1])
    with pytest.raises(Unreachable, match="joint limits"):
        inverse(CFG, [0.3, 0.1, 0.5])  # z above the vertical axis' range


def test_jacobian_matches_finite_differences():
    q = np.array([0.4, 0.9, 0.2])
    eps = 1e-7
    numeric = np.stack(
        [(forward(CFG, q + eps * e) - forward(CFG, q - eps * e)) / (2 * eps) for e in np.eye(3)],
        axis=1,
    )
    assert np.allclose(jacobian(CFG, q), numeric, atol=1e-6)
