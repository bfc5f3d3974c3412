"""Rotations and the pitch / roll parameterisation of a gravity-aligned ERP frame.

All matrices are right-handed 3x3 rotations in the OpenCV camera frame (x right,
y down, z forward).  ``rotation_x(a)`` rotates by ``a`` about +x, i.e. it maps
+y towards +z.

A camera pitched **up** by ``pitch`` and rolled by ``roll`` has

    R_erp_from_cam = R_x(pitch) @ R_z(roll)

and a heading ``yaw`` about the gravity axis (+y, down) comes first:
``R_y(yaw) @ R_x(pitch) @ R_z(roll)`` (:func:`rotation_from_yaw_pitch_roll`).
The pitch / roll camera's optical axis ``(0, 0, 1)`` lands at ``(0, -sin p, cos p)`` in the ERP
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
    "rotation_from_rotvec",
    "cross_matrix",
    "rotation_x",
    "rotation_y",
    "rotation_z",
    "rotation_from_pitch_roll",
    "pitch_roll_from_rotation",
    "rotation_from_yaw_pitch_roll",
    "yaw_pitch_roll_from_rotation",
    "check_rotation",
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


def rotation_from_yaw_pitch_roll(yaw: Any, pitch: Any, roll: Any = 0.0) -> Any:
    """``R_y(yaw) @ R_x(pitch) @ R_z(roll)``: a camera turned by ``yaw`` about gravity, pitched, rolled.

    This is ``R_gravity_from_cam`` of a dataset sample and the ``R_erp_from_cam`` of an ERP
    patch centred at longitude ``yaw`` (DAC's yaw augmentation); ``yaw = 0`` gives
    :func:`rotation_from_pitch_roll`.

    Args:
        yaw: heading about the gravity (+y, down) axis; ``R_y`` maps +z towards +x.
        pitch: upward pitch of the optical axis.
        roll: roll about the optical axis.

    Returns:
        3x3 rotation (float64 NumPy, or a tensor when an angle is a tensor).

    Example:
        >>> import numpy as np
        >>> R = rotation_from_yaw_pitch_roll(0.3, np.deg2rad(20.0), -0.1)
        >>> tuple(round(a, 6) for a in yaw_pitch_roll_from_rotation(R))
        (0.3, 0.349066, -0.1)
    """
    R = rotation_from_pitch_roll(pitch, roll)
    y = _angle(yaw, "yaw")
    if is_torch(R) and not is_torch(y):
        import torch

        y = torch.as_tensor(y, dtype=R.dtype, device=R.device)
    Ry = rotation_y(y)
    if is_torch(Ry) and not is_torch(R):
        import torch

        R = torch.as_tensor(R, dtype=Ry.dtype, device=Ry.device)
    return Ry @ R


def yaw_pitch_roll_from_rotation(R: Any) -> Tuple[float, float, float]:
    """Inverse of :func:`rotation_from_yaw_pitch_roll`: ``(yaw, pitch, roll)`` in radians.

    The yaw is read from the optical axis' horizontal direction and removed; the yaw-free
    remainder goes through :func:`pitch_roll_from_rotation`.  For a camera looking straight
    up or down the yaw is undefined and returned as 0 (the roll then absorbs it).

    Args:
        R: 3x3 rotation (``R_gravity_from_cam``), NumPy or Torch.

    Returns:
        ``(yaw, pitch, roll)`` as Python floats.
    """
    M = check_rotation(R, "R")
    axis = M[:, 2]
    horizontal = math.hypot(axis[0], axis[2])
    yaw = math.atan2(axis[0], axis[2]) if horizontal > 1e-12 else 0.0
    M0 = rotation_y(-yaw) @ M
    # numerically the remaining yaw is ~1e-16; clear it so the no-yaw check passes
    M0[0, 2] = 0.0 if abs(M0[0, 2]) < 1e-9 else M0[0, 2]
    pitch, roll = pitch_roll_from_rotation(M0, atol=1e-6)
    return float(yaw), float(pitch), float(roll)


def check_rotation(R: Any, name: str) -> np.ndarray:
    """``R`` (NumPy, Torch or nested lists) as a float64 3x3 proper rotation, or an error naming ``name``.

    Raises:
        TypeError: not a real matrix.
        ValueError: not 3x3, not finite, not orthonormal (1e-5) or a reflection.
    """
    try:
        M = np.array(R.detach().cpu().numpy() if is_torch(R) else R, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a 3x3 real matrix, got {type(R).__name__}") from exc
    if M.shape != (3, 3):
        raise ValueError(f"{name} must have shape (3, 3), got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise ValueError(f"{name} must be finite")
    # a rotation's entries lie in [-1, 1]: larger ones are refused before M @ M.T could overflow
    if np.abs(M).max() > 1 + 1e-5 or np.abs(M @ M.T - np.eye(3)).max() > 1e-5 or np.linalg.det(M) < 0:
        raise ValueError(f"{name} must be a proper rotation matrix (orthonormal, det +1)")
    return M


def matrix_from_quaternion(q: Any) -> np.ndarray:
    """The rotation matrix of a unit quaternion ``(w, x, y, z)`` (Hamilton convention,
    as Eigen, Basalt and COLMAP use it); the quaternion is normalised first.

    >>> matrix_from_quaternion([np.cos(0.25), 0, 0, np.sin(0.25)]).round(6).tolist() == rotation_z(0.5).round(6).tolist()
    True
    """
    a = np.asarray(q, dtype=np.float64)
    if a.shape != (4,) or not np.all(np.isfinite(a)) or not np.abs(a).max() > 0:
        raise ValueError(f"a quaternion must be 4 finite numbers, not all zero; got {a.tolist()}")
    a = a / np.abs(a).max()  # scaled first: the norm of components near 1e308 would overflow
    w, x, y, z = a / np.linalg.norm(a)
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


def cross_matrix(v: Any) -> np.ndarray:
    """``(..., 3) -> (..., 3, 3)``: the matrices ``[v]_x`` with ``[v]_x @ a == cross(v, a)`` (NumPy)."""
    v = np.asarray(v, dtype=np.float64)
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1),
                     np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def rotation_from_rotvec(w: Any) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` of rotation vectors ``w`` ``(..., 3)`` (axis times angle, radians;
    Rodrigues' formula, with its series below 1e-8 rad so that tiny steps stay exact) -- OpenCV's ``rvec``.

    >>> import numpy as np
    >>> R = rotation_from_rotvec([0.0, 0.0, np.pi / 2])
    >>> np.allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    True
    """
    w = np.asarray(w, dtype=np.float64)
    if w.shape[-1:] != (3,):
        raise ValueError(f"rotation vectors must have shape (..., 3), got {w.shape}")
    th = np.linalg.norm(w, axis=-1)[..., None, None]
    K = cross_matrix(w)
    small = th < 1e-8
    safe = np.where(small, 1.0, th)
    a = np.where(small, 1.0 - th ** 2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - th ** 2 / 24.0, (1.0 - np.cos(safe)) / safe ** 2)
    return np.asarray(np.eye(3) + a * K + b * (K @ K))
