import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from strawpick import geometry as g


def test_box_format_round_trips():
    boxes = np.array([[10.0, 20.0, 50.0, 80.0], [0.0, 0.0, 1.0, 2.0]])
    assert np.allclose(g.xywh_to_xyxy(g.xyxy_to_xywh(boxes)), boxes)
    assert np.allclose(g.tlwh_to_xyxy(g.xyxy_to_tlwh(boxes)), boxes)
    assert np.allclose(g.xyah_to_xyxy(g.xyxy_to_xyah(boxes)), boxes)
    assert np.allclose(g.xyxy_to_xyah(boxes)[0], [30.0, 50.0, 40.0 / 60.0, 60.0])


def test_iou_matrix_known_values():
    a = np.array([[0, 0, 10, 10]])
    b = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30], [0, 0, 0, 0]])
    assert np.allclose(g.iou_matrix_xyxy(a, b), [[1.0, 50 / 150, 0.0, 0.0]])


@given(st.floats(0.1, 3.0), st.floats(-0.5, 0.5), st.floats(-0.5, 0.5))
def test_deproject_inverts_project(z, x, y):
    intr = g.Intrinsics.from_fov(640, 480, 69.0, 42.0)
    p = np.array([[x, y, z]])
    uv = g.project_points(p, intr)
    assert np.allclose(g.deproject_pixels(uv, [z], intr), p, atol=1e-9)


def test_intrinsics_fov_and_validation():
    intr = g.Intrinsics.from_fov(640, 480, 69.0, 42.0)
    h, v = intr.fov_deg
    assert h == pytest.approx(69.0) and v == pytest.approx(42.0)
    with pytest.raises(ValueError, match="focal"):
        g.Intrinsics(640, 480, 0.0, 1.0, 320, 240)


def test_transform_invert_and_rotation_direction():
    t = g.make_transform(g.rotation_z(np.pi / 2), [1.0, 2.0, 3.0])
    p = np.array([[1.0, 0.0, 0.0]])
    assert np.allclose(g.transform_points(t, p), [[1.0, 3.0, 3.0]])
    assert np.allclose(g.transform_points(g.invert_transform(t), g.transform_points(t, p)), p)
    # counter-clockwise seen from above: +x rotates onto +y
    assert np.allclose(g.rotate_2d(np.array([1.0, 0.0]), np.pi / 2), [0.0, 1.0])
