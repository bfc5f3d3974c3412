"""Rotations and the pitch/roll convention of DESIGN.md."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camgeo import (
    pitch_roll_from_rotation,
    rotation_from_pitch_roll,
    rotation_x,
    rotation_y,
    rotation_z,
)

angles = st.floats(-math.pi, math.pi, allow_nan=False)


@pytest.mark.parametrize("fn,axis", [(rotation_x, 0), (rotation_y, 1), (rotation_z, 2)])
def test_right_handed(fn, axis):
    # a quarter turn about axis i maps e_{i+1} to e_{i+2} (cyclic), right-handed
    e = np.eye(3)
    R = fn(math.pi / 2)
    np.testing.assert_allclose(R @ e[(axis + 1) % 3], e[(axis + 2) % 3], atol=1e-15)
    assert R.dtype == np.float64 and R.shape == (3, 3)


@settings(max_examples=30)
@given(angles)
def test_orthonormal(a):
    for fn in (rotation_x, rotation_y, rotation_z):
        R = fn(a)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_pitch_up_puts_axis_at_negative_latitude():
    p = math.radians(25.0)
    axis = rotation_from_pitch_roll(p, 0.0) @ np.array([0.0, 0.0, 1.0])
    lat = math.atan2(axis[1], math.hypot(axis[0], axis[2]))
    assert lat == pytest.approx(-p)
    # "up" is -y in the OpenCV frame: the axis has a negative y component
    assert axis[1] < 0


def test_roll_dips_camera_right_side():
    R = rotation_from_pitch_roll(0.0, math.radians(10))
    right = R @ np.array([1.0, 0.0, 0.0])
    assert right[1] > 0  # +y is down


@settings(max_examples=40)
@given(st.floats(-1.5, 1.5), angles)
def test_pitch_roll_round_trip(p, r):
    got = pitch_roll_from_rotation(rotation_from_pitch_roll(p, r))
    assert got[0] == pytest.approx(p, abs=1e-12)
    assert math.remainder(got[1] - r, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)


def test_pitch_roll_rejects_yaw_and_non_rotations():
    with pytest.raises(ValueError, match="yaw"):
        pitch_roll_from_rotation(rotation_y(0.3))
    with pytest.raises(ValueError, match="rotation"):
        pitch_roll_from_rotation(2 * np.eye(3))
    with pytest.raises(ValueError, match="shape"):
        pitch_roll_from_rotation(np.eye(2))
    with pytest.raises(TypeError, match="pitch"):
        rotation_from_pitch_roll("a")
    with pytest.raises(ValueError, match="finite"):
        rotation_x(float("nan"))


def test_torch_matches_numpy_and_is_differentiable():
    torch = pytest.importorskip("torch")
    p = torch.tensor(0.3, dtype=torch.float64, requires_grad=True)
    R = rotation_from_pitch_roll(p, 0.2)
    np.testing.assert_allclose(R.detach().numpy(), rotation_from_pitch_roll(0.3, 0.2), atol=1e-15)
    R[1, 2].backward()  # R[1, 2] = -sin(p)
    assert p.grad.item() == pytest.approx(-math.cos(0.3))


def test_rotation_from_rotvec_matches_opencv_rodrigues_and_is_batched():
    """camgeo's only rotation-vector map (used by calibration and the Manhattan-frame search) against
    cv2.Rodrigues, including angles near 0 (the series branch) and near pi, and batched shapes."""
    cv2 = pytest.importorskip("cv2")
    from camgeo.rotation import cross_matrix, rotation_from_rotvec

    rng = np.random.default_rng(3)
    axes = rng.normal(size=(40, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([[0.0, 1e-12, 5e-9, 2e-8, 1e-4], rng.uniform(0, np.pi, 33), [np.pi - 1e-9, np.pi]])
    w = axes * angles[:, None]
    R = rotation_from_rotvec(w)
    assert R.shape == (40, 3, 3)
    for wi, Ri in zip(w, R):
        np.testing.assert_allclose(Ri, cv2.Rodrigues(wi)[0], atol=1e-12)
        np.testing.assert_allclose(Ri @ Ri.T, np.eye(3), atol=1e-13)
    np.testing.assert_array_equal(rotation_from_rotvec(w.reshape(4, 10, 3)), R.reshape(4, 10, 3, 3))
    v, a = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(cross_matrix(v) @ a, np.cross(v, a), atol=1e-14)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        rotation_from_rotvec([1.0, 2.0])


def test_huge_entries_are_refused_without_overflow_warnings():
    """A rotation or quaternion with an entry near 1e308 (the io fuzz found them in Kalibr/OpenVINS
    T_imu_cam and Basalt poses) is refused or normalised without a NumPy overflow warning."""
    import warnings

    from camgeo.rotation import check_rotation, matrix_from_quaternion

    R = np.eye(3)
    R[0, 0] = -1e308
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match="T_imu_cam must be a proper rotation"):
            check_rotation(R, "T_imu_cam")
        np.testing.assert_allclose(matrix_from_quaternion([1e308, 0.0, 0.0, 1e308]),
                                   matrix_from_quaternion([1.0, 0.0, 0.0, 1.0]), atol=1e-15)
        with pytest.raises(ValueError, match="not all zero"):
            matrix_from_quaternion([0.0, 0.0, 0.0, 0.0])


def test_rigid_transforms_with_huge_entries_are_refused_without_warnings(tmp_path):
    """The io fuzz's OpenVINS / Kalibr ``T_imu_cam`` with a -1e308 entry: a CameraFileError (files) or a
    ValueError (Rig), never a NumPy overflow warning from R^T R."""
    import warnings

    from camgeo.io import CameraFileError
    from camgeo.io._base import rigid
    from camgeo.rig import _check_rigid

    T = np.eye(4)
    T[0, 0] = -1e308
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(CameraFileError, match="magnitude"):
            rigid(tmp_path / "cams.yaml", T.tolist(), "cam0/T_imu_cam")
        with pytest.raises(ValueError, match="T_cam_imu is not rigid"):
            _check_rigid(T, "T_cam_imu")
