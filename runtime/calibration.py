"""The camera -> arm extrinsic calibration: 4x4 rigid transforms stored as YAML.

File format (metres)::

    camera_to_arm:
      rotation: [[r00, r01, r02], [r10, r11, r12], [r20, r21, r22]]
      translation: [tx, ty, tz]

A point p_camera (RealSense optical frame: x right, y down, z forward) maps to the arm frame
(SCARA base, z up) as R @ p_camera + t.

A robot with more RGB-D cameras lists the others after the first, each in the same format::

    camera_to_arm: {rotation: ..., translation: ...}     # camera 1, the main view
    extra_cameras:
      - camera_to_arm: {rotation: ..., translation: ...} # camera 2
      - ...

``camera_to_arm`` stays the first camera's, so a one-camera file reads as it always did
(:func:`load_extrinsic` reads only it); :func:`load_extrinsics` reads them all. A camera's
intrinsics are not stored here: every frame carries its own (``RGBDFrame.intrinsics``).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from strawpick.atomic import atomic_write
from strawpick.errors import StrawpickError
from strawpick.geometry import make_transform

EXTRA = "extra_cameras"


class CalibrationError(StrawpickError, ValueError):
    pass


def _read(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError:
        raise CalibrationError(f"{path}: no such calibration file") from None
    if not isinstance(data, dict) or "camera_to_arm" not in data:
        raise CalibrationError(f"{path}: expected a top-level 'camera_to_arm' mapping")
    return data


def _transform(path: Path, name: str, block: Any) -> np.ndarray:
    """The (4, 4) transform of one ``camera_to_arm`` block; ``name`` is its place in the file."""
    try:
        rotation = np.array(block["rotation"], dtype=np.float64)
        translation = np.array(block["translation"], dtype=np.float64)
    except (KeyError, TypeError, ValueError) as exc:
        raise CalibrationError(
            f"{path}: {name} needs rotation (3x3) and translation (3): {exc}"
        ) from None
    if rotation.shape != (3, 3) or translation.shape != (3,):
        raise CalibrationError(
            f"{path}: {name}.rotation must be 3x3 and translation 3, "
            f"got {rotation.shape} and {translation.shape}"
        )
    for field, value in (("rotation", rotation), ("translation", translation)):
        if not np.all(np.isfinite(value)):
            raise CalibrationError(f"{path}: {name}.{field} {value.tolist()} is not finite")
    if not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-6) or np.linalg.det(rotation) < 0:
        raise CalibrationError(f"{path}: {name}.rotation is not a proper rotation matrix")
    return make_transform(rotation, translation)


def load_extrinsic(path: str | Path) -> np.ndarray:
    """Read the (first) camera -> arm transform; (4, 4) float64. Errors name the file and the
    field."""
    path = Path(path)
    return _transform(path, "camera_to_arm", _read(path)["camera_to_arm"])


def load_extrinsics(path: str | Path) -> tuple[np.ndarray, ...]:
    """Every camera's (4, 4) camera -> arm transform, the first camera's first (a one-camera
    file gives one). A malformed ``extra_cameras`` entry is refused, naming its index."""
    path = Path(path)
    data = _read(path)
    out = [_transform(path, "camera_to_arm", data["camera_to_arm"])]
    extra = data.get(EXTRA, [])
    if extra is None:
        extra = []
    if not isinstance(extra, list):
        raise CalibrationError(
            f"{path}: {EXTRA} must be a list of {{camera_to_arm: ...}} entries, "
            f"got {type(extra).__name__}"
        )
    for k, entry in enumerate(extra):
        name = f"{EXTRA}[{k}].camera_to_arm"
        if not isinstance(entry, dict) or "camera_to_arm" not in entry:
            raise CalibrationError(f"{path}: {EXTRA}[{k}] needs a 'camera_to_arm' mapping")
        out.append(_transform(path, name, entry["camera_to_arm"]))
    return tuple(out)


def _block(transform: np.ndarray) -> dict[str, Any]:
    t = np.asarray(transform, dtype=np.float64)
    return {"rotation": t[:3, :3].tolist(), "translation": t[:3, 3].tolist()}


def save_extrinsic(transform: np.ndarray, path: str | Path) -> Path:
    """Write a (4, 4) camera -> arm transform in the format :func:`load_extrinsic` reads."""
    return save_extrinsics([transform], path)


def save_extrinsics(transforms: Sequence[np.ndarray], path: str | Path) -> Path:
    """Write one or more (4, 4) transforms, the first camera's first (:func:`load_extrinsics`
    reads them back; with one, the file is exactly :func:`save_extrinsic`'s)."""
    if len(transforms) == 0:
        raise CalibrationError(f"{path}: no camera to write")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data: dict[str, Any] = {"camera_to_arm": _block(transforms[0])}
    if len(transforms) > 1:
        data[EXTRA] = [{"camera_to_arm": _block(t)} for t in transforms[1:]]
    atomic_write(path, yaml.safe_dump(data, sort_keys=False))
    return path
