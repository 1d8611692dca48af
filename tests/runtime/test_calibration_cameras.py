"""Calibration files with more than one camera: round trip, the one-camera format unchanged,
malformed second cameras refused with the field named."""

import numpy as np
import pytest
import yaml

from strawpick.geometry import make_transform, rotation_z
from strawpick.runtime.calibration import (
    CalibrationError,
    load_extrinsic,
    load_extrinsics,
    save_extrinsic,
    save_extrinsics,
)

FIRST = make_transform(np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]), [0.0, 0.0, 0.25])
SECOND = make_transform(rotation_z(0.6) @ FIRST[:3, :3], [0.2, 0.05, 0.25])


def test_two_cameras_round_trip_and_the_first_reads_alone(tmp_path):
    path = save_extrinsics([FIRST, SECOND], tmp_path / "c.yaml")
    both = load_extrinsics(path)
    assert len(both) == 2
    np.testing.assert_allclose(both[0], FIRST)
    np.testing.assert_allclose(both[1], SECOND)
    np.testing.assert_allclose(load_extrinsic(path), FIRST)  # a one-camera reader


def test_one_camera_file_is_unchanged(tmp_path):
    a = save_extrinsic(FIRST, tmp_path / "a.yaml")
    b = save_extrinsics([FIRST], tmp_path / "b.yaml")
    assert a.read_text() == b.read_text()
    assert set(yaml.safe_load(a.read_text())) == {"camera_to_arm"}
    (only,) = load_extrinsics(a)
    np.testing.assert_allclose(only, FIRST)


def _with_extra(tmp_path, extra):
    path = save_extrinsic(FIRST, tmp_path / "c.yaml")
    data = yaml.safe_load(path.read_text())
    data["extra_cameras"] = extra
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ({"camera_to_arm": {}}, "extra_cameras must be a list"),
        ([{"rotation": [[1, 0, 0]]}], r"extra_cameras\[0\] needs a 'camera_to_arm'"),
        (
            [{"camera_to_arm": {"rotation": np.eye(3).tolist(), "translation": [0, 0]}}],
            r"extra_cameras\[0\].camera_to_arm.rotation must be 3x3 and translation 3",
        ),
        (
            [{"camera_to_arm": {"rotation": (2 * np.eye(3)).tolist(), "translation": [0, 0, 0]}}],
            r"extra_cameras\[0\].camera_to_arm.rotation is not a proper rotation",
        ),
        (
            [{"camera_to_arm": {"translation": [0, 0, 0]}}],
            r"extra_cameras\[0\].camera_to_arm needs rotation",
        ),
    ],
)
def test_malformed_second_camera_is_refused(tmp_path, extra, message):
    path = _with_extra(tmp_path, extra)
    with pytest.raises(CalibrationError, match=message):
        load_extrinsics(path)
    np.testing.assert_allclose(load_extrinsic(path), FIRST)  # the first camera still reads


def test_no_camera_to_write(tmp_path):
    with pytest.raises(CalibrationError, match="no camera"):
        save_extrinsics([], tmp_path / "c.yaml")
