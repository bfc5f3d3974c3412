"""Rotations and the pitch / roll parameterisation of a gravity-aligned ERP frame.

All matrices are right-handed 3x3 rotations in the OpenCV camera frame (x right,
y down, z forward).  ``rotation_x(a)`` rotates by ``a`` about +x, i.e. it maps
+y towards +z.

A camera pitched **up** by ``pitch`` and rolled by ``roll`` has

    R_erp_from_cam = R_x(pitch) @ R_z(roll)

so its optical axis ``(0, 0, 1)`` lands at ``(0, -sin p, cos p)`` in the ERP
frame: latitude ``-pitch`` (latitude is positive downward).  ``R_z(roll)``
turns the camera's +x axis towards +y: the right side of the camera dips, so
image content appears rotated counter-clockwise by ``roll``.

Every function accepts Python floats (returning float64 NumPy arrays) or 0-d
Torch tensors (returning a tensor of the same dtype and device, differentiable).
"""

from __future__ import annotations

import math
from typing import Any, Tuple

import numpy as np

from .backend import is_torch, real_scalar

__all__ = [
    "rotation_x",
    "rotation_y",
    "rotation_z",
    "rotation_from_pitch_roll",
    "pitch_roll_from_rotation",
    "matrix_from_quaternion",
    "quaternion_from_matrix",
]


def _angle(a: Any, name: str) -> Any:
    if is_torch(a):
        if a.numel() != 1:
            raise ValueError(f"{name} must be a scalar angle, got shape {tuple(a.shape)}")
        if not a.is_floating_point():
            a = a.double()
        return a.reshape(())
    return real_scalar(a, name, "a real number (radians)")


def _build(a: Any, name: str, rows: Any) -> Any:
    a = _angle(a, name)
    if is_torch(a):
        import torch

        c, s = torch.cos(a), torch.sin(a)
        one, zero = torch.ones_like(a), torch.zeros_like(a)
        return torch.stack([torch.stack(r) for r in rows(c, s, one, zero)])
    cf, sf = math.cos(a), math.sin(a)
    return np.array(rows(cf, sf, 1.0, 0.0), dtype=np.float64)


def rotation_x(a: Any) -> Any:
    """Right-handed rotation by ``a`` radians about +x (maps +y towards +z).

    Args:
        a: angle in radians (float or 0-d tensor).

    Returns:
        3x3 float64 NumPy array (or a tensor like ``a``).
    """
    return _build(a, "a", lambda c, s, o, z: [[o, z, z], [z, c, -s], [z, s, c]])


def rotation_y(a: Any) -> Any:
    """Right-handed rotation by ``a`` radians about +y (maps +z towards +x).

    Args:
        a: angle in radians (float or 0-d tensor).

    Returns:
        3x3 float64 NumPy array (or a tensor like ``a``).
    """
    return _build(a, "a", lambda c, s, o, z: [[c, z, s], [z, o, z], [-s, z, c]])


def rotation_z(a: Any) -> Any:
    """Right-handed rotation by ``a`` radians about +z (maps +x towards +y).

    Args:
        a: angle in radians (float or 0-d tensor).

    Returns:
        3x3 float64 NumPy array (or a tensor like ``a``).
    """
    return _build(a, "a", lambda c, s, o, z: [[c, -s, z], [s, c, z], [z, z, o]])


def rotation_from_pitch_roll(pitch: Any, roll: Any = 0.0) -> Any:
    """``R_erp_from_cam = R_x(pitch) @ R_z(roll)`` for a camera pitched up by ``pitch``.

    The camera's optical axis then sits at latitude ``-pitch`` of the
    gravity-aligned ERP frame (latitude positive downward).

    Args:
        pitch: upward pitch in radians.
        roll: roll about the optical axis in radians.

    Returns:
        3x3 rotation (float64 NumPy, or a tensor when an angle is a tensor).

    Example:
        >>> import numpy as np
        >>> R = rotation_from_pitch_roll(np.deg2rad(30.0))
        >>> axis = R @ np.array([0.0, 0.0, 1.0])
        >>> round(float(np.rad2deg(np.arcsin(axis[1]))), 6)   # latitude of the axis
        -30.0
    """
    p, r = _angle(pitch, "pitch"), _angle(roll, "roll")
    if is_torch(p) or is_torch(r):
        import torch

        ref = p if is_torch(p) else r
        p = p if is_torch(p) else torch.as_tensor(p, dtype=ref.dtype, device=ref.device)
        r = r if is_torch(r) else torch.as_tensor(r, dtype=ref.dtype, device=ref.device)
    return rotation_x(p) @ rotation_z(r)


def pitch_roll_from_rotation(R: Any, atol: float = 1e-6) -> Tuple[float, float]:
    """Inverse of :func:`rotation_from_pitch_roll`: ``(pitch, roll)`` in radians.

    ``R`` must be a rotation with no yaw component (``R[0, 2] == 0`` up to
    ``atol``); any other matrix raises ``ValueError``.  For
    ``R = R_x(p) R_z(r)``: ``R[0] = (cos r, -sin r, 0)``, ``R[:, 2] = (0, -sin p, cos p)``.

    Args:
        R: 3x3 rotation matrix (NumPy or Torch).
        atol: tolerance of the orthonormality and no-yaw checks.

    Returns:
        ``(pitch, roll)`` as Python floats.
    """
    M = R.detach().cpu().numpy() if is_torch(R) else np.asarray(R)
    if M.shape != (3, 3):
        raise ValueError(f"R must have shape (3, 3), got {M.shape}")
    if not np.issubdtype(M.dtype, np.floating):
        raise TypeError(f"R must be a floating point matrix, got dtype {M.dtype}")
    M = M.astype(np.float64)
    if not np.all(np.isfinite(M)):
        raise ValueError("R must be finite")
    if np.abs(M @ M.T - np.eye(3)).max() > atol * 10 or np.linalg.det(M) < 0:
        raise ValueError("R must be a proper rotation matrix (orthonormal, det +1)")
    if abs(M[0, 2]) > atol:
        raise ValueError(
            f"R has a yaw component (R[0, 2] = {M[0, 2]:.3g}); it is not R_x(pitch) @ R_z(roll)"
        )
    pitch = math.atan2(-M[1, 2], M[2, 2])
    roll = math.atan2(-M[0, 1], M[0, 0])
    return pitch, roll


def matrix_from_quaternion(q: Any) -> np.ndarray:
    """The rotation matrix of a unit quaternion ``(w, x, y, z)`` (Hamilton convention,
    as Eigen, Basalt and COLMAP use it); the quaternion is normalised first.

    >>> matrix_from_quaternion([np.cos(0.25), 0, 0, np.sin(0.25)]).round(6).tolist() == rotation_z(0.5).round(6).tolist()
    True
    """
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def quaternion_from_matrix(R: Any) -> np.ndarray:
    """The unit quaternion ``(w, x, y, z)`` with ``w >= 0`` of a rotation matrix
    (inverse of :func:`matrix_from_quaternion`; Shepperd's method, stable for every angle)."""
    m = np.asarray(R, dtype=np.float64)
    t = np.trace(m)
    cands = [t, m[0, 0], m[1, 1], m[2, 2]]
    i = int(np.argmax(cands))
    if i == 0:
        s = 2.0 * np.sqrt(1.0 + t)
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif i == 1:
        s = 2.0 * np.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif i == 2:
        s = 2.0 * np.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    out = np.array(q)
    out /= np.linalg.norm(out)
    return -out if out[0] < 0 else out
