"""camgeo.fit / fit_points with the Torch L-BFGS backend (issue 17 item 4): gradients by autograd
through ``project`` of a camera with tensor parameters, the same results as the SciPy path."""

from __future__ import annotations

import math

import numpy as np
import pytest

import camgeo
from camgeo.fitting import fit_points
from camgeo.rotation import rotation_from_yaw_pitch_roll

pytest.importorskip("scipy")
torch = pytest.importorskip("torch")

B = dict(width=1024, height=1024, cx=511.5, cy=515.2)


def checkerboard_views(cam: camgeo.CameraModel, n_views: int = 6) -> tuple:
    """Corners of a 9 x 6 checkerboard (4 cm squares) at ``n_views`` poses, in the camera frame,
    and their pixels through ``cam`` (the valid ones)."""
    gx, gy = np.meshgrid(np.arange(9) * 0.04, np.arange(6) * 0.04)
    board = np.stack([gx.ravel() - 0.16, gy.ravel() - 0.10, np.zeros(gx.size)], axis=-1)
    rng = np.random.default_rng(5)
    pts = []
    for _ in range(n_views):
        yaw, pitch, roll = rng.uniform(-0.6, 0.6), rng.uniform(-0.5, 0.5), rng.uniform(-0.3, 0.3)
        R = rotation_from_yaw_pitch_roll(yaw, pitch, roll)
        t = np.array([rng.uniform(-0.15, 0.15), rng.uniform(-0.1, 0.1), rng.uniform(0.25, 0.45)])
        pts.append(board @ R.T + t)
    pts = np.concatenate(pts)
    uv, ok = cam.project(pts)
    return pts[ok], uv[ok]


def test_checkerboard_recovers_a_kb_lens_both_backends() -> None:
    true = camgeo.KannalaBrandt(**B, fx=330, fy=331, k1=0.02, k2=-0.003, k3=4e-4, k4=-2e-5)
    pts, uv = checkerboard_views(true)
    assert len(pts) > 200
    init = camgeo.KannalaBrandt(**{**B, "cx": 500.0, "cy": 500.0}, fx=300, fy=300)
    res_t = fit_points(pts, uv, init, backend="torch")
    res_s = fit_points(pts, uv, init, backend="scipy")
    for k, v in true.params.items():
        assert res_t.camera.params[k] == pytest.approx(v, rel=1e-6, abs=1e-8), k
        assert res_t.camera.params[k] == pytest.approx(res_s.camera.params[k], rel=1e-6, abs=1e-8), k
    assert res_t.rms_px < 1e-5 and res_s.rms_px < 1e-5


@pytest.mark.parametrize("model", ["kannala_brandt", "double_sphere", "mei"])
def test_torch_fit_to_itself_matches_scipy(model: str) -> None:
    cams = {
        "kannala_brandt": lambda: camgeo.KannalaBrandt(**B, fx=330, fy=331, k1=0.02, k2=-0.003, k3=4e-4, k4=-2e-5),
        "double_sphere": lambda: camgeo.DoubleSphere(**B, fx=320, fy=322, xi=0.3, alpha=0.62),
        "mei": lambda: camgeo.Mei(**B, fx=800, fy=802, xi=1.4, k1=-0.1, k2=0.02, p1=1e-3, p2=-5e-4),
    }
    cam = cams[model]()
    res = camgeo.fit(cam, model, samples=16, backend="torch")
    for k, v in cam.params.items():
        assert res.camera.params[k] == pytest.approx(v, rel=1e-6, abs=1e-8), k
    assert res.rms_px < 1e-5


def test_torch_cross_model_fit_matches_scipy() -> None:
    """An approximate fit (a 190 degree KB lens by a Double Sphere): both backends find the same optimum."""
    kb = camgeo.KannalaBrandt(width=1280, height=1280, fx=370, fy=370, cx=639.5, cy=639.5,
                              k1=0.02, k2=-0.004, k3=3e-4, k4=-1e-5)
    kw = dict(samples=16, max_angle=math.radians(95))
    res_s = camgeo.fit(kb, "double_sphere", **kw)
    res_t = camgeo.fit(kb, "double_sphere", backend="torch", **kw)
    assert res_t.rms_px == pytest.approx(res_s.rms_px, rel=1e-3)
    for k, v in res_s.camera.params.items():
        assert res_t.camera.params[k] == pytest.approx(v, rel=1e-4, abs=1e-6), k


def test_backend_and_input_errors() -> None:
    cam = camgeo.KannalaBrandt(**B, fx=330, fy=331)
    with pytest.raises(ValueError, match="backend"):
        camgeo.fit(cam, "kannala_brandt", backend="jax")
    with pytest.raises(ValueError, match="points must be"):
        fit_points(np.zeros((10, 2)), np.zeros((10, 2)), cam)
    with pytest.raises(ValueError, match="at least 8"):
        fit_points(np.ones((3, 3)), np.ones((3, 2)), cam)
    with pytest.raises(ValueError, match="free names unknown"):
        fit_points(np.ones((9, 3)), np.ones((9, 2)), cam, free=["fx", "w"])
