"""The picking system's geometry: ring gripper and D435 mount, as validated configs.

Shared by the MJCF builder (:mod:`strawpick.sim_eval.mjcf`) and the simulated devices
(:mod:`strawpick.sim_eval.robot`, :mod:`strawpick.sim_eval.camera`). SI units; poses in the arm
frame (SCARA base on joint 1's axis, z up), which is the simulator's world frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from strawpick.config import check_range, spec
from strawpick.constants import IMAGE_HEIGHT, IMAGE_WIDTH
from strawpick.geometry import Intrinsics, make_transform
from strawpick.runtime.picking_config import GripperConfig as PickGripper

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class GripperConfig(PickGripper):
    """The ring gripper at the top of the vertical axis: the runtime's ring plus its mechanism.

    ``r_gri`` (inherited from :class:`strawpick.runtime.picking_config.GripperConfig`, the one
    source of the ring's size) is the clear opening radius at the fingers' inner surfaces: the
    paper's 35 mm aperture. n_fingers capsules of ``finger_length`` and radius
    ``finger_radius`` hinge at radius ``r_wide`` around the axis, at the cutter plane; tilting
    inward they form a ring whose clear radius is r_gri at the tip (open, finger-top centres
    on r_gri + finger_radius), or a cone that meets on the axis (closed). Upright fingers are
    the wide opening (clear radius r_wide - finger_radius). The tip (forward kinematics point)
    is the centre of the ring at the r_gri opening. Below the cutter plane is the cavity the
    berry falls into. Every radius this class takes or returns is a *clear* radius (axis to the
    fingers' inner surfaces at their tops).
    """

    r_wide: float = spec(0.025, unit="m", lo=0.006, hi=0.08, help="finger hinge radius")
    finger_length: float = spec(0.04, unit="m", lo=0.01, hi=0.12)
    finger_radius: float = spec(0.0025, unit="m", lo=0.0005, hi=0.01)
    n_fingers: int = spec(8, lo=3, hi=16)
    cavity_depth: float = spec(0.07, unit="m", lo=0.02, hi=0.2)
    close_time: float = spec(0.3, unit="s", lo=0.01, hi=5.0, help="full open -> closed")
    sensor_margin: float = spec(0.01, unit="m", lo=0.0, hi=0.05, help="IR beam below cutter")

    def __post_init__(self) -> None:
        check_range(self)
        if not self.r_gri + self.finger_radius < self.r_wide:
            raise ValueError(
                f"GripperConfig.r_gri {self.r_gri} + finger_radius {self.finger_radius} must be "
                f"below r_wide {self.r_wide} (the open finger tops lean inward from the hinges)"
            )
        if self.r_wide - self.finger_radius - self.closed_radius > self.finger_length:
            raise ValueError(
                f"GripperConfig.finger_length {self.finger_length} is too short to close "
                f"from r_wide {self.r_wide}"
            )

    @property
    def closed_radius(self) -> float:
        """Clear radius of the closed fingers (their capsule tops 1.2 finger radii off axis)."""
        return 0.2 * self.finger_radius

    @property
    def wide_radius(self) -> float:
        """Clear radius of the wide opening (upright fingers)."""
        return self.r_wide - self.finger_radius

    def tilt(self, radius: float) -> float:
        """Inward finger tilt [rad] that puts the clear radius at the tops at ``radius`` [m]."""
        reach = self.r_wide - self.finger_radius - radius
        return float(np.arcsin(np.clip(reach / self.finger_length, 0.0, 1.0)))

    def radius(self, tilt: float) -> float:
        """Clear radius [m] at the finger tops at inward tilt ``tilt`` [rad]."""
        return float(self.r_wide - self.finger_radius - self.finger_length * np.sin(tilt))

    @property
    def cutter_z(self) -> float:
        """Cutter plane (finger hinges) below the tip, gripper frame [m] (negative)."""
        return -self.finger_length * float(np.cos(self.tilt(self.r_gri)))

    @property
    def cavity_radius(self) -> float:
        return self.r_wide + 0.004


@dataclass(frozen=True)
class CameraConfig:
    """A D435-like RGB-D camera: colour intrinsics from the field of view, depth model, mount.

    position / look_at: arm frame [m]; the optical frame is x right, y down, z forward with the
    image's up along +z of the arm frame. Depth noise sigma = depth_noise * z^2 (1.5 mm at
    0.3 m by default, the paper's 1-2 mm), correlated over ``noise_block`` pixels; pixels at
    depth jumps above ``edge_jump`` lose their depth with probability ``edge_hole_p``, dark
    pixels (luminance below ``dark_level``) with ``dark_hole_p``; depth outside [min_depth,
    max_depth] is 0.
    """

    width: int = spec(IMAGE_WIDTH, lo=16, hi=4096)
    height: int = spec(IMAGE_HEIGHT, lo=16, hi=4096)
    hfov_deg: float = spec(69.0, unit="deg", lo=10.0, hi=170.0)
    vfov_deg: float = spec(42.0, unit="deg", lo=10.0, hi=170.0)
    position: Vec3 = (0.0, 0.0, 0.25)
    look_at: Vec3 = (0.0, 0.32, 0.33)
    depth_noise: float = spec(0.0167, unit="1/m", lo=0.0, hi=1.0)
    noise_block: int = spec(4, unit="px", lo=1, hi=64, help="depth noise correlation cell")
    edge_jump: float = spec(0.02, unit="m", lo=0.0, hi=1.0)
    edge_hole_p: float = spec(0.5, lo=0.0, hi=1.0)
    dark_level: float = spec(0.06, lo=0.0, hi=1.0)
    dark_hole_p: float = spec(0.7, lo=0.0, hi=1.0)
    min_depth: float = spec(0.105, unit="m", lo=0.0, hi=10.0)
    max_depth: float = spec(3.0, unit="m", lo=0.1, hi=50.0)

    def __post_init__(self) -> None:
        check_range(self)
        if np.linalg.norm(np.subtract(self.look_at, self.position)) < 1e-6:
            raise ValueError(f"CameraConfig.look_at {self.look_at} equals position")

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics.from_fov(self.width, self.height, self.hfov_deg, self.vfov_deg)

    @property
    def camera_to_arm(self) -> np.ndarray:
        """(4, 4) optical frame -> arm frame."""
        z = np.subtract(self.look_at, self.position).astype(np.float64)
        z /= np.linalg.norm(z)
        x = np.cross(z, [0.0, 0.0, 1.0])
        if np.linalg.norm(x) < 1e-6:
            raise ValueError(f"CameraConfig: looking straight along z from {self.position}")
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        return make_transform(np.stack([x, y, z], axis=1), np.array(self.position, float))


def second_camera() -> CameraConfig:
    """The optional second D435: on the robot's frame 0.2 m to the side of the first (+x, along
    the row) and 5 cm nearer the row, at the first's height, converging on the same point of
    the plant (0, 0.32, 0.33), about 35 deg round from the first's axis.

    Why there: the obstacles the first camera misses are berries hidden behind front berries
    along its line of sight; a view from the side looks past the front berries' flanks, as
    a wider stereo baseline would (about 35 deg moves a berry 3 cm behind another by 2 cm
    sideways in the image, more than a berry's radius). It hangs beside the arm's column,
    where it stays clear of the arm's reach and of the row, as the first does, and it looks
    at the same working volume, so both views cover the target's region."""
    return CameraConfig(position=(0.2, 0.05, 0.25), look_at=(0.0, 0.32, 0.33))


def robot_cameras(count: int) -> tuple[CameraConfig, ...]:
    """The first ``count`` (1 or 2) cameras of the simulated robot, the first camera first."""
    if count not in (1, 2):
        raise ValueError(f"cameras: 1 or 2, got {count}")
    return (CameraConfig(), second_camera())[:count]
