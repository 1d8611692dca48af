"""SCARA kinematics: two revolute joints in the horizontal plane plus a vertical linear axis.

Joint vector q = (theta1 [rad], theta2 [rad], z [m]). The arm frame has its origin on the
first joint's axis, z up; the gripper tip sits at

    x = l1 cos(theta1) + l2 cos(theta1 + theta2)
    y = l1 sin(theta1) + l2 sin(theta1 + theta2)
    z = z

The default link lengths and limits are the project's choice for a picking arm that reaches a
table row from below (the paper gives no numbers); a robot's own go in the runtime config.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strawpick.config import check_range, spec


class Unreachable(ValueError):
    """A Cartesian point outside the workspace or the joint limits; no motion is commanded."""


@dataclass(frozen=True)
class ScaraConfig:
    l1: float = spec(0.25, unit="m", lo=0.05, hi=2.0, help="first link length")
    l2: float = spec(0.20, unit="m", lo=0.05, hi=2.0, help="second link length")
    theta1_limits: tuple[float, float] = spec((-2.6, 2.6), unit="rad", lo=-np.pi, hi=np.pi)
    theta2_limits: tuple[float, float] = spec((-2.6, 2.6), unit="rad", lo=-np.pi, hi=np.pi)
    z_limits: tuple[float, float] = spec((0.0, 0.45), unit="m", lo=-2.0, hi=2.0)
    max_speed: tuple[float, float, float] = spec(
        (1.5, 2.0, 0.15), unit="rad/s, rad/s, m/s", lo=0.0, hi=20.0
    )
    max_accel: tuple[float, float, float] = spec(
        (6.0, 8.0, 1.0), unit="rad/s2, rad/s2, m/s2", lo=0.0, hi=200.0
    )

    def __post_init__(self) -> None:
        check_range(self)
        for name in ("theta1_limits", "theta2_limits", "z_limits"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"ScaraConfig.{name}: lower limit {lo} must be below {hi}")

    @property
    def lower(self) -> np.ndarray:
        return np.array([self.theta1_limits[0], self.theta2_limits[0], self.z_limits[0]])

    @property
    def upper(self) -> np.ndarray:
        return np.array([self.theta1_limits[1], self.theta2_limits[1], self.z_limits[1]])

    @property
    def speed(self) -> np.ndarray:
        return np.array(self.max_speed, dtype=np.float64)


def forward(cfg: ScaraConfig, q: np.ndarray) -> np.ndarray:
    """(3,) joints -> (3,) gripper tip position, arm frame, metres."""
    t1, t2, z = (float(v) for v in q)
    return np.array(
        [
            cfg.l1 * np.cos(t1) + cfg.l2 * np.cos(t1 + t2),
            cfg.l1 * np.sin(t1) + cfg.l2 * np.sin(t1 + t2),
            z,
        ]
    )


def within_limits(cfg: ScaraConfig, q: np.ndarray, tol: float = 1e-9) -> bool:
    q = np.asarray(q, dtype=np.float64)
    return bool(np.all(q >= cfg.lower - tol) and np.all(q <= cfg.upper + tol))


def inverse_all(cfg: ScaraConfig, p: np.ndarray) -> list[np.ndarray]:
    """Every joint solution for the tip at ``p`` (3,) within the joint limits.

    Up to two: theta2 >= 0 first, then theta2 < 0. The stretched arm (r = l1 + l2) and the
    folded arm (r = |l1 - l2|) are singular and give one solution. Empty when unreachable.
    """
    x, y, z = (float(v) for v in p)
    r2 = x * x + y * y
    c2 = (r2 - cfg.l1**2 - cfg.l2**2) / (2 * cfg.l1 * cfg.l2)
    if c2 > 1 + 1e-12 or c2 < -1 - 1e-12:
        return []
    c2 = float(np.clip(c2, -1.0, 1.0))
    s2_abs = np.sqrt(max(0.0, 1 - c2 * c2))
    solutions = []
    for s2 in (s2_abs, -s2_abs) if s2_abs > 1e-12 else (0.0,):
        t2 = np.arctan2(s2, c2)
        t1 = np.arctan2(y, x) - np.arctan2(cfg.l2 * s2, cfg.l1 + cfg.l2 * c2)
        t1 = (t1 + np.pi) % (2 * np.pi) - np.pi
        q = np.array([t1, t2, z])
        if within_limits(cfg, q):
            solutions.append(q)
    return solutions


def inverse(cfg: ScaraConfig, p: np.ndarray, near: np.ndarray | None = None) -> np.ndarray:
    """Joints for the tip at ``p`` (3,); the solution closest to ``near`` when two exist.

    Raises :class:`Unreachable` naming the point and the reason.
    """
    solutions = inverse_all(cfg, p)
    if not solutions:
        r = float(np.hypot(p[0], p[1]))
        if r > cfg.l1 + cfg.l2 or r < abs(cfg.l1 - cfg.l2):
            reason = (
                f"horizontal reach {r:.4f} m outside [{abs(cfg.l1 - cfg.l2):.4f}, "
                f"{cfg.l1 + cfg.l2:.4f}] m"
            )
        else:
            reason = "joint limits exclude both elbow solutions"
        raise Unreachable(
            f"point {np.round(np.asarray(p, float), 4).tolist()} is unreachable: {reason}"
        )
    if near is None or len(solutions) == 1:
        return solutions[0]
    near = np.asarray(near, dtype=np.float64)
    return min(solutions, key=lambda q: float(np.sum((q - near) ** 2)))


def jacobian(cfg: ScaraConfig, q: np.ndarray) -> np.ndarray:
    """(3, 3) d(tip)/d(q) at joints ``q``."""
    t1, t2, _ = (float(v) for v in q)
    s1, c1 = np.sin(t1), np.cos(t1)
    s12, c12 = np.sin(t1 + t2), np.cos(t1 + t2)
    return np.array(
        [
            [-cfg.l1 * s1 - cfg.l2 * s12, -cfg.l2 * s12, 0.0],
            [cfg.l1 * c1 + cfg.l2 * c12, cfg.l2 * c12, 0.0],
            [0.0, 0.0, 1.0],
        ]
    )


def limit_joint_velocity(
    cfg: ScaraConfig,
    q: np.ndarray,
    qd: np.ndarray,
    dt: float,
    previous: np.ndarray | None = None,
) -> np.ndarray:
    """(3,) ``qd`` made safe for one control period ``dt`` [s] starting at joints ``q``.

    First scaled uniformly (keeping its direction) into the speed limits; with ``previous``
    (the last command), the change from it is scaled uniformly into the acceleration limits;
    last, each joint is clipped so that q + qd dt stays inside the position limits (safety
    wins over smoothness). A joint already outside its limits may only stand still or move
    back in, at most at its speed limit.
    """
    q = np.asarray(q, dtype=np.float64)
    qd = np.array(qd, dtype=np.float64)
    speed = cfg.speed
    ratio = float(np.max(np.abs(qd) / np.maximum(speed, 1e-12)))
    if ratio > 1.0:
        qd = qd / ratio
    if previous is not None:
        prev = np.clip(np.asarray(previous, dtype=np.float64), -speed, speed)
        step = qd - prev
        room = np.asarray(cfg.max_accel, dtype=np.float64) * dt
        ratio = float(np.max(np.abs(step) / np.maximum(room, 1e-12)))
        qd = prev + (step / ratio if ratio > 1.0 else step)
    lo = np.minimum(np.maximum((cfg.lower - q) / dt, -speed), 0.0)
    hi = np.maximum(np.minimum((cfg.upper - q) / dt, speed), 0.0)
    return np.clip(qd, lo, hi)


def joint_velocity_command(
    cfg: ScaraConfig,
    q: np.ndarray,
    p_desired: np.ndarray,
    gain: float,
    dt: float,
    previous: np.ndarray | None = None,
) -> np.ndarray:
    """(3,) joint speeds [rad/s, rad/s, m/s] that move the tip from FK(q) towards ``p_desired``.

    The paper's stage-1 servo (Fig. 7): the Cartesian error is converted into joint errors
    through the inverse kinematics (the elbow solution nearest to ``q``), and a proportional
    controller turns them into speeds: qd = gain (IK(p) - q), never overshooting in one period
    (gain dt <= 1) and limited by :func:`limit_joint_velocity` (acceleration too when the
    ``previous`` command is given). Because both q and IK(p) are
    inside the joint box, every intermediate command stays inside it too.

    Raises :class:`Unreachable` for a point outside the workspace; nothing is commanded then.
    """
    q = np.asarray(q, dtype=np.float64)
    q_goal = inverse(cfg, p_desired, near=q)
    k = min(gain, 1.0 / dt)
    return limit_joint_velocity(cfg, q, k * (q_goal - q), dt, previous)
