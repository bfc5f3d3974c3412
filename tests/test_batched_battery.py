"""The camera battery for batched and tensor parameters (issue 17), over the WHOLE registry.

Every model registered in :func:`camgeo.list_camera_models` has a representative camera in
``test_camera_battery.CASES`` (a missing case fails the battery), so each model, including
one added later, is checked here for:

* a batch of three different cameras (NumPy and Torch) gives, element by element, the
  values and validity of the three scalar cameras -- project and unproject;
* gradients of ``project`` and ``unproject`` with respect to EVERY parameter, per batch
  element, equal central finite differences in float64 (relative 1e-6 of the largest
  derivative of that parameter; a 4-point central stencil, so truncation is O(h^4));
* parameter gradients stay finite when the batch holds invalid (NaN, zero) points;
* the domain constants of a batch are those of its elements.
"""

from __future__ import annotations

from typing import Any, Callable, Dict

import numpy as np
import pytest
from test_camera_battery import CASES, MODELS, Case, directions, scaled_points

import camgeo
from camgeo import CameraModel

torch = pytest.importorskip("torch")

B = 2
#: relative tolerance of the parameter gradients against finite differences (issue 17)
GRAD_RTOL = 1e-6


@pytest.fixture(params=MODELS)
def case(request: pytest.FixtureRequest) -> Case:
    return CASES[request.param]


def variants(cam: CameraModel, n: int) -> Dict[str, list]:
    """``n`` slightly different parameter sets around ``cam``'s (all inside every model's ranges)."""
    out: Dict[str, list] = {}
    for k, v in cam.params.items():
        if k in ("cx", "cy"):
            out[k] = [v + 1.5 * i for i in range(n)]
        else:
            out[k] = [v * (1.0 + 0.013 * i) for i in range(n)]
    return out


def inner_points(case: Case, n: int, seed: int) -> np.ndarray:
    """Directions inside the model's ``must`` cone (away from its domain edge), per camera."""
    return scaled_points(directions(B * n, 0.9 * case.must_deg, seed=seed, min_deg=1.0), seed=seed + 1).reshape(B, n, 3)


@pytest.mark.parametrize("framework", ["numpy", "torch"])
def test_batch_matches_scalar_cameras(case: Case, framework: str) -> None:
    cam = case.make()
    vals = variants(cam, 3)
    singles = [cam.replace(**{k: v[i] for k, v in vals.items()}) for i in range(3)]
    batch = camgeo.stack(singles)
    if framework == "torch":
        batch = batch.to(dtype=torch.float64)
    assert batch.batch_shape == (3,) and len(batch) == 3
    pts = scaled_points(directions(3 * 40, case.probe_deg, seed=30)).reshape(3, 40, 3)
    x = torch.from_numpy(pts) if framework == "torch" else pts
    uv, ok = batch.project(x)
    rays, rok = batch.unproject(uv)
    assert tuple(uv.shape) == (3, 40, 2) and tuple(rays.shape) == (3, 40, 3)
    uv, ok, rays, rok = (np.asarray(a) for a in (uv, ok, rays, rok))
    for i, single in enumerate(singles):
        uv_i, ok_i = single.project(pts[i])
        np.testing.assert_array_equal(ok[i], ok_i)
        np.testing.assert_allclose(uv[i], uv_i, rtol=1e-12, atol=1e-9)
        r_i, rok_i = single.unproject(uv_i)
        np.testing.assert_array_equal(rok[i], rok_i)
        np.testing.assert_allclose(rays[i], r_i, rtol=0, atol=1e-12)


def _fd_check(case: Case, op: Callable[[CameraModel, Any], Any], x: Any, weights: Any) -> None:
    """Autograd of ``sum(op(cam, x) * weights)`` w.r.t. every parameter against finite differences."""
    cam = case.make()
    base = {k: torch.tensor(v, dtype=torch.float64) for k, v in variants(cam, B).items()}

    def loss(params: Dict[str, Any]) -> Any:
        return (op(type(cam)(width=cam.width, height=cam.height, **params), x) * weights).sum()

    leaves = {k: v.clone().requires_grad_(True) for k, v in base.items()}
    loss(leaves).backward()
    for k in base:
        grad = leaves[k].grad
        assert grad is not None, f"no gradient reached parameter {k}"
        fd = torch.zeros(B, dtype=torch.float64)
        for i in range(B):
            h = 1e-6 * max(abs(float(base[k][i])), 0.1)

            def at(step: float, k: str = k, i: int = i) -> float:
                p = {kk: vv.clone() for kk, vv in base.items()}
                p[k][i] += step
                with torch.no_grad():
                    return float(loss(p))

            fd[i] = (8.0 * (at(h) - at(-h)) - (at(2 * h) - at(-2 * h))) / (12.0 * h)
        scale = float(fd.abs().max())
        err = float((grad - fd).abs().max())
        assert err <= GRAD_RTOL * scale, f"d/d{k}: autograd {grad.tolist()} vs finite differences {fd.tolist()}"


def test_project_parameter_gradients(case: Case) -> None:
    pts = torch.from_numpy(inner_points(case, 6, seed=31))
    w = torch.from_numpy(np.random.default_rng(32).normal(size=(B, 6, 2)))

    def op(cam: CameraModel, x: Any) -> Any:
        uv, ok = cam.project(x)
        assert bool(ok.all())
        return uv

    _fd_check(case, op, pts, w)


def test_unproject_parameter_gradients(case: Case) -> None:
    cam = case.make()
    start = type(cam)(width=cam.width, height=cam.height, **{k: np.array(v) for k, v in variants(cam, B).items()})
    uv, ok = start.project(inner_points(case, 6, seed=33))
    assert ok.all()
    w = torch.from_numpy(np.random.default_rng(34).normal(size=(B, 6, 3)))

    def op(cam: CameraModel, x: Any) -> Any:
        rays, rok = cam.unproject(x)
        assert bool(rok.all())
        return rays

    _fd_check(case, op, torch.from_numpy(uv), w)


def test_unproject_pixel_gradients_batched(case: Case) -> None:
    """d rays / d uv of a batched camera (the implicit-function step) against gradcheck."""
    cam = case.make()
    batch = type(cam)(width=cam.width, height=cam.height,
                      **{k: torch.tensor(v, dtype=torch.float64) for k, v in variants(cam, B).items()})
    uv, _ = batch.project(torch.from_numpy(inner_points(case, 3, seed=35)))
    q = uv.detach().requires_grad_(True)
    assert torch.autograd.gradcheck(lambda t: batch.unproject(t)[0], (q,), eps=1e-6, atol=1e-5, rtol=1e-4)


def test_parameter_gradients_finite_with_invalid_entries(case: Case) -> None:
    cam = case.make()
    params = {k: torch.tensor(v, dtype=torch.float64, requires_grad=True) for k, v in variants(cam, B).items()}
    batch = type(cam)(width=cam.width, height=cam.height, **params)
    pts = inner_points(case, 4, seed=36)
    pts[0, 0] = np.nan
    pts[1, 1] = 0.0
    uv, ok = batch.project(torch.from_numpy(pts))
    assert not bool(ok[0, 0]) and not bool(ok[1, 1]) and bool(ok[:, 2:].all())
    q = uv.detach().clone()
    q[1, 0] = float("nan")
    rays, _ = batch.unproject(q)
    (uv.sum() + rays.sum()).backward()
    for k, t in params.items():
        assert t.grad is not None and bool(torch.isfinite(t.grad).all()), f"gradient of {k} not finite"


def test_domain_constants_per_element(case: Case) -> None:
    cam = case.make()
    vals = variants(cam, 3)
    singles = [cam.replace(**{k: v[i] for k, v in vals.items()}) for i in range(3)]
    batch = camgeo.stack(singles)
    for key, value in singles[0].__dict__.items():
        if isinstance(value, float):
            np.testing.assert_array_equal(getattr(batch, key), [getattr(s, key) for s in singles])
    fov = batch.fov(samples=101)
    np.testing.assert_array_equal(fov.max_angle, [s.fov(samples=101).max_angle for s in singles])


@pytest.mark.parametrize("framework", ["numpy", "torch"])
def test_chunked_batched_project_identical(case: Case, framework: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """Large CPU batches are projected in pieces (groups of cameras, parts of one camera's points)."""
    from camgeo.cameras import base

    cam = case.make()
    batch = type(cam)(width=cam.width, height=cam.height, **{k: np.array(v) for k, v in variants(cam, 3).items()})
    if framework == "torch":
        batch = batch.to(dtype=torch.float64)
    pts = scaled_points(directions(3 * 20, case.probe_deg, seed=37)).reshape(3, 20, 3)
    pts[1, 3] = np.nan
    x = torch.from_numpy(pts) if framework == "torch" else pts
    uv_ref, ok_ref = batch.project(x)
    for chunk in (16, 5):  # groups of cameras / parts of one camera's points, ragged ends
        monkeypatch.setattr(base, "_CHUNK", chunk)
        uv, ok = batch.project(x)
        np.testing.assert_array_equal(np.asarray(ok), np.asarray(ok_ref))
        np.testing.assert_array_equal(np.asarray(uv), np.asarray(uv_ref))
