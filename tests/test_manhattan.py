"""The Manhattan-frame search shared by gravity and self-calibration (camgeo.calib._manhattan).

Great-circle normals are drawn for lines along the three axes of a known rotation (each normal
perpendicular to its axis, tilted by a known noise), mixed with outliers in random directions; the
search must find the frame, label the lines, and refuse line sets that hold a single direction.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from camgeo.calib._manhattan import LineSet, assign, manhattan_frame, refine_direction
from camgeo.rotation import rotation_from_rotvec, rotation_from_yaw_pitch_roll


def _normals(R: np.ndarray, per_axis: int, noise: float, outliers: int, rng: np.random.Generator,
             axes: tuple = (0, 1, 2)) -> tuple:
    """Unit normals of lines along ``R``'s columns ``axes`` (``n . v_k`` of std ``noise``), then outliers."""
    out, labels = [], []
    for k in axes:
        v = R[:, k]
        a = rng.normal(size=(per_axis, 3))
        n = a - (a @ v)[:, None] * v  # perpendicular to v ...
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        n = n + rng.normal(scale=noise, size=(per_axis, 1)) * v  # ... then tilted off it
        out.append(n / np.linalg.norm(n, axis=1, keepdims=True))
        labels += [k] * per_axis
    o = rng.normal(size=(outliers, 3))
    out.append(o / np.linalg.norm(o, axis=1, keepdims=True))
    return np.concatenate(out), np.array(labels + [-1] * outliers)


def _axis_errors(R: np.ndarray, found: np.ndarray) -> np.ndarray:
    """Angle (radians) from each true axis to the nearest found axis (either sign)."""
    return np.arccos(np.clip(np.abs(R.T @ found).max(axis=1), 0.0, 1.0))


@settings(max_examples=15, deadline=None)
@given(yaw=st.floats(-math.pi, math.pi), pitch=st.floats(-1.2, 1.2), roll=st.floats(-0.5, 0.5),
       seed=st.integers(0, 1000))
def test_frame_with_per_line_noise(yaw: float, pitch: float, roll: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    R = np.asarray(rotation_from_yaw_pitch_roll(yaw, pitch, roll))
    normals, truth = _normals(R, 25, 1e-3, 30, rng)
    lines = LineSet(normals, np.full(len(normals), 1e-3), rng.uniform(20, 200, len(normals)))
    found = manhattan_frame(lines, np.random.default_rng(0))
    assert found is not None
    fit = found[0]
    assert np.allclose(fit.R.T @ fit.R, np.eye(3), atol=1e-9) and np.linalg.det(fit.R) > 0
    assert _axis_errors(R, fit.R).max() < math.radians(0.1)
    inl = truth >= 0
    # every line along an axis is labelled with the found axis that matches its true one
    match = np.argmax(np.abs(R.T @ fit.R), axis=1)  # true axis -> found axis
    assert np.mean(fit.labels[inl] == match[truth[inl]]) > 0.95
    assert fit.counts.min() >= 20
    # the covariance predicts the error scale (1e-3 / sqrt(25) per axis, within a factor of a few)
    assert 1e-5 < math.sqrt(np.trace(fit.cov)) < 2e-3


def test_frame_with_one_angular_tolerance_as_self_calibration_uses_it() -> None:
    rng = np.random.default_rng(3)
    R = np.asarray(rotation_from_yaw_pitch_roll(0.4, -0.3, 0.1))
    normals, truth = _normals(R, 20, math.radians(0.8), 25, rng)  # lines of a slightly wrong camera
    lines = LineSet.with_tolerance(normals, rng.uniform(20, 200, len(normals)), math.radians(3.0))
    assert np.allclose(lines.threshold, math.sin(math.radians(3.0)))
    found = manhattan_frame(lines, np.random.default_rng(1), count=600)
    assert found is not None
    assert _axis_errors(R, found[0].R).max() < math.radians(0.5)
    labels, d = assign(lines, found[0].R)
    assert np.all(d[labels >= 0] < math.sin(math.radians(3.0)))
    assert np.mean(labels[truth >= 0] >= 0) > 0.97


def test_a_single_direction_is_no_frame_but_a_direction() -> None:
    rng = np.random.default_rng(5)
    R = np.asarray(rotation_from_yaw_pitch_roll(0.2, 0.5, 0.0))
    normals, _ = _normals(R, 40, 1e-3, 0, rng, axes=(1,))
    lines = LineSet(normals, np.full(len(normals), 1e-3), np.ones(len(normals)))
    assert manhattan_frame(lines, np.random.default_rng(0)) is None
    v, m, var = refine_direction(lines, R[:, 1] + 0.01)
    assert math.acos(min(1.0, abs(float(v @ R[:, 1])))) < math.radians(0.05) and m.all() and var < 1e-6


def test_too_few_lines() -> None:
    lines = LineSet(np.eye(3)[[0, 1, 2, 0, 1]], np.full(5, 1e-3), np.ones(5))
    assert manhattan_frame(lines, np.random.default_rng(0)) is None
    w = np.array([0.3, -0.2, 0.5])  # the rotation steps the refinement takes (camgeo.rotation, tested there)
    Rw = rotation_from_rotvec(w)
    assert np.allclose(Rw @ w, w) and np.allclose(Rw.T @ Rw, np.eye(3))


@pytest.mark.parametrize("tol_deg", [1.0, 3.0])
def test_assign_respects_the_threshold(tol_deg: float) -> None:
    R = np.eye(3)
    t = math.radians(tol_deg)
    c = math.sqrt(0.5)  # each normal is far from y and z: only its distance to x decides

    def normal(a: float) -> list:
        return [math.sin(a), c * math.cos(a), c * math.cos(a)]

    normals = np.array([normal(0.5 * t), normal(2.0 * t)])  # misses x by half / twice the tolerance
    labels, _ = assign(LineSet.with_tolerance(normals, np.ones(2), t), R)
    assert labels.tolist() == [0, -1]
