"""The camera API over the whole registry with fuzzed parameters and inputs (issue 28, items 1-3).

* Far pixels (up to 1e308) with any accepted distortion give an invalid entry or the unit ray
  towards that pixel: checked against an exact closed form where one exists (the division
  model), else by projecting the ray back onto its pixel.  The models whose image reaches to
  infinity approach an edge of their domain there (UCM / EUCM / Double Sphere with
  ``alpha <= 1/2``, a pole of OpenCV's rational factor): the fuzzer found valid rays there
  that did not project, or projected 10% off.
* Half precision: float16 / bfloat16 inputs are computed in float32 and returned in the
  input's dtype, for every model (they used to overflow in a solver's clip, or to run the
  model in 11 bits).
* Extreme and subnormal coefficients are accepted and stay exact (the camera equals the one
  with a zero there wherever the term is below double precision), or are refused with an
  error naming the parameter; nothing warns (``warnings.simplefilter("error")``).

Cameras come from ``test_camera_battery.CASES`` (one per registered model); the fuzzed
parameters are the battery's distortion terms scaled by factors in ``[-4, 4]``.
"""

from __future__ import annotations

import math
import warnings
from decimal import Decimal, localcontext
from typing import Dict

import numpy as np
import pytest
from conftest import requires_torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from test_camera_battery import CASES, MODELS, directions
from test_camera_extremes import _far_pixels

import camgeo
from camgeo import CameraModel

try:
    import torch
except ImportError:  # pragma: no cover - torch is part of the test extra
    torch = None

_FOCAL = ("fx", "fy", "cx", "cy")


def _distortion(cam: CameraModel) -> list[str]:
    return [n for n in cam.param_names if n not in _FOCAL]


def _fuzzed(model: str, factors: list[float]) -> CameraModel | None:
    """The battery camera of ``model`` with each distortion term scaled (a zero one set to ``f / 10``)."""
    cam = CASES[model].make()
    kw = {n: (v * f if v != 0 else 0.1 * f) for (n, v), f in zip(cam.params.items(), [1.0] * 4 + factors)
          if n not in _FOCAL}
    try:
        return cam.replace(**kw)
    except ValueError:  # outside the model's domain: refused (tests/test_camera_extremes.py names the parameter)
        return None


def assert_far_pixels_resolved(cam: CameraModel, seed: int) -> None:
    """Valid rays of far pixels are unit vectors that project back onto their pixel (1e-6 of its distance)."""
    uv = _far_pixels(cam, np.random.default_rng(seed))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        rays, ok = cam.unproject(uv)
        back, bok = cam.project(rays[ok])
    assert np.isfinite(rays).all()
    np.testing.assert_array_equal(rays[~ok], 0.0)
    np.testing.assert_allclose(np.linalg.norm(rays[ok], axis=-1), 1.0, rtol=0, atol=1e-12)
    assert bok.all(), f"{cam!r}: {int((~bok).sum())} valid pixels' rays do not project, e.g. {uv[ok][~bok][:2]}"
    d = uv[ok] - np.array([cam.cx, cam.cy])
    s = np.maximum(np.abs(d).max(axis=-1), max(cam.size))[:, None]  # (units in which nothing overflows)
    err = np.hypot(*((back - uv[ok]) / s).T)
    bound = 1e-6 * np.maximum(np.hypot(*(d / s).T), max(cam.size) / s[:, 0])
    worst = int(np.argmax(err / bound)) if err.size else 0
    assert (err <= bound).all(), f"{cam!r}: pixel {uv[ok][worst]} comes back at {back[worst]}"


# the fuzzer's finds: valid far rays on an asymptote of the domain that missed their pixel
_FOUND: Dict[str, list] = {
    "unified": [[0.0769]],  # alpha = 0.047
    "extended_unified": [[0.0526, 1.6564]],  # alpha = 0.033, beta = 1.72
    "double_sphere": [[-1.3103, 0.0627], [2.9495, 0.3604]],  # xi = 0.262, alpha = 0.038 / xi = -0.59, alpha = 0.216
    "opencv": [[-1.8647, 0.4630, -0.7935, 3.8987, -3.2556, 3.5880, 1.2192, -0.5699, -0.0187, -0.3113, -0.5262,
                -3.3657, 3.8561, 0.3310],
               # prism terms alone (an unbounded image) / with a rational pole: warnings from the 2-D solve
               [0.0] * 11 + [1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 3.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0]],
    "mei": [[0.0, -1.0, 0.0, -1.0, 0.0]],  # xi = 0, k1 = 0.12, p1: the distortion's Jacobian overflowed at 90 deg
}


@pytest.mark.parametrize("model", MODELS)
def test_far_pixels_of_the_fuzzers_finds(model: str) -> None:
    for factors in _FOUND.get(model, []):
        cam = _fuzzed(model, factors)
        assert cam is not None, factors
        assert_far_pixels_resolved(cam, 41)


@pytest.mark.parametrize("model", MODELS)
def test_far_pixels_with_fuzzed_parameters(model: str) -> None:
    n = len(_distortion(CASES[model].make()))

    @given(st.lists(st.floats(-4.0, 4.0), min_size=n, max_size=n), st.integers(0, 2**16))
    @settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    def run(factors: list[float], seed: int) -> None:
        cam = _fuzzed(model, factors)
        if cam is not None:
            assert_far_pixels_resolved(cam, seed)

    run()


def _exact_division_ray(cam: CameraModel, u: float, v: float) -> np.ndarray:
    """The division model's unit ray ``(m, 1 + k |m|^2) / norm`` in 60-digit decimal arithmetic."""
    with localcontext() as ctx:
        ctx.prec = 60
        p = {k: Decimal(x) for k, x in cam.params.items()}
        mx, my = (Decimal(u) - p["cx"]) / p["fx"], (Decimal(v) - p["cy"]) / p["fy"]
        w = 1 + p["k"] * (mx * mx + my * my)
        n = (mx * mx + my * my + w * w).sqrt()
        return np.array([float(mx / n), float(my / n), float(w / n)])


@pytest.mark.parametrize("k", [-0.18, -1e-6, 0.05])
def test_division_far_pixels_are_the_exact_ray(k: float) -> None:
    """The issue's reproducer: (1e200, 1e200) through k = -0.18 looks behind the camera, and that is
    right (for k < 0 the ray turns past 90 degrees as |m| grows); the ray equals the closed form."""
    cam = camgeo.Division(width=1280, height=960, fx=610.5, fy=609.8, cx=641.2, cy=478.9, k=k)
    uv = np.array([[1e200, 1e200], [-3e150, 2e100], [1e6, -1e6], [5e3, 7e2], [1.7e308, -1.7e308]])
    rays, ok = cam.unproject(uv)
    for (u, v), ray, valid in zip(uv, rays, ok):
        if k < 0:
            assert valid, (u, v)
        if valid:
            np.testing.assert_allclose(ray, _exact_division_ray(cam, u, v), rtol=1e-14, atol=1e-300)
    if k == -0.18:  # the issue's numbers: (1.7e-197, 1.7e-197, -1.0), which is the exact ray
        assert rays[0, 2] == -1.0 and 1.69e-197 < rays[0, 0] < 1.70e-197


# ------------------------------------------------------------- half precision
def _probe(cam: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    case = CASES[cam.model]
    pix = cam.scaled(0.05).pixel_grid().reshape(-1, 2) * 20.0 + 9.5  # pixels across the whole image
    return pix, directions(64, case.probe_deg, seed=7)


@requires_torch
@pytest.mark.parametrize("model", camgeo.list_camera_models())
def test_half_precision_is_computed_in_float32(model: str) -> None:
    """float16 / bfloat16 in: the float32 result, cast to the input's dtype, with its validity."""
    cam = CASES[model].make()
    pix, pts = _probe(cam)
    for half in (torch.float16, torch.bfloat16, np.float16):
        for op, x in (("unproject", pix), ("project", pts)):
            xh = x.astype(np.float16) if half is np.float16 else torch.from_numpy(x).to(half)
            ref, ref_ok = getattr(cam, op)(xh.astype(np.float32) if half is np.float16 else xh.float())
            with warnings.catch_warnings():
                warnings.simplefilter("error")
                out, ok = getattr(cam, op)(xh)
            with np.errstate(over="ignore"):  # (the reference's pixels beyond 65504: inf)
                want = np.asarray(ref).astype(np.float16) if half is np.float16 else ref.to(half).float().numpy()
            # pixels beyond float16's range (65504) are invalid, with the sentinel
            want_ok = np.asarray(ref_ok) & np.isfinite(want).all(axis=-1)
            want = np.where(want_ok[:, None], want, 0.0 if op == "unproject" else camgeo.INVALID_PIXEL)
            assert out.dtype == xh.dtype, (op, half)
            np.testing.assert_array_equal(np.asarray(ok), want_ok, err_msg=f"{op} {half}")
            assert want_ok.mean() > 0.5, (op, half)
            np.testing.assert_array_equal(np.asarray(out.float() if torch.is_tensor(out) else out), want)


@requires_torch
def test_half_precision_overflow_and_gradients() -> None:
    """A pixel beyond float16's 65504 is invalid (sentinel), never inf marked valid; gradients reach half inputs."""
    cam = camgeo.Pinhole(width=640, height=480, fx=500.0, fy=500.0, cx=319.5, cy=239.5)
    pts = np.array([[1.0, 0.0, 1e-3], [0.1, 0.2, 1.0]])
    for x in (torch.from_numpy(pts).half(), pts.astype(np.float16)):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            uv, ok = cam.project(x)
        assert np.asarray(ok).tolist() == [False, True]
        np.testing.assert_array_equal(np.asarray(uv[0]), camgeo.INVALID_PIXEL)
    px = torch.tensor([[100.0, 200.0]], dtype=torch.float16, requires_grad=True)
    rays, ok = cam.unproject(px)
    rays.sum().backward()
    assert px.grad.dtype == torch.float16 and torch.isfinite(px.grad).all() and (px.grad != 0).any()
    batch = cam.replace(fx=np.array([500.0, 400.0]))  # batched cameras keep the rule
    out, ok = batch.unproject(torch.from_numpy(_probe(CASES["pinhole"].make())[0][:5]).half())
    assert out.dtype == torch.float16 and out.shape == (2, 5, 3) and ok.all()


# ---------------------------------------------------------------- coefficients
_EXTREMES = [5e-324, -1e-310, 1e-200, -1e6, 1e12]


def _exercise(cam: CameraModel) -> None:
    """What a user does with a camera: rays of pixels, projections, a dict round trip."""
    cam.unproject(np.array([[cam.cx, cam.cy], [0.0, 0.0], [cam.width - 1.0, cam.height / 3], [-1e5, 3e7]]))
    cam.project(directions(40, 179.0, seed=3))
    assert camgeo.camera_from_dict(cam.to_dict()) == cam


def _same_where_in_range(cam: CameraModel, ref: CameraModel) -> None:
    """``cam`` (a subnormal or tiny term) equals ``ref`` (that term 0) on the image and the rays it shows."""
    pts = directions(100, CASES[ref.model].probe_deg, seed=5)
    uv_r, ok_r = ref.project(pts)
    uv, ok = cam.project(pts)
    near = ok_r & (np.abs(uv_r).max(axis=-1) < 10 * max(ref.size))
    np.testing.assert_array_equal(ok[near], True)
    np.testing.assert_allclose(uv[near], uv_r[near], rtol=1e-12, atol=1e-9)
    grid = ref.scaled(0.05).pixel_grid().reshape(-1, 2) * 20.0 + 9.5
    r_r, v_r = ref.unproject(grid)
    r, v = cam.unproject(grid)
    np.testing.assert_array_equal(v, v_r)
    np.testing.assert_allclose(r, r_r, rtol=0, atol=1e-12)


@pytest.mark.parametrize("model", MODELS)
def test_extreme_coefficients_accepted_exactly_or_refused_by_name(model: str) -> None:
    """Every distortion term at subnormal, tiny and huge values, on the battery camera (and the tiny
    ones on the camera without distortion too): refused naming the term, or a working camera -- and for
    tiny terms the camera with a zero there, to double precision.  No NumPy warning on the way."""
    cam = CASES[model].make()
    bare = cam.replace(**{n: 0.0 for n in _distortion(cam) if n in cam.defaults})
    for name in _distortion(cam):
        for base, values in ((cam, _EXTREMES), (bare, _EXTREMES[:3])):
            for value in values:
                with warnings.catch_warnings():
                    warnings.simplefilter("error")
                    try:
                        c = base.replace(**{name: value})
                    except (ValueError, TypeError) as exc:
                        assert type(exc) in (ValueError, TypeError), repr(exc)  # (not LinAlgError ...)
                        assert name in str(exc), f"{model} {name}={value}: {exc}"
                        continue
                    _exercise(c)
                    if abs(value) <= 1e-100:
                        try:
                            ref = base.replace(**{name: 0.0})
                        except ValueError:  # (a term that may not be 0, e.g. EUCM's beta)
                            continue
                        _same_where_in_range(c, ref)


@pytest.mark.parametrize("model", [m for m in MODELS if _distortion(CASES[m].make())])
def test_random_coefficients_over_the_registry(model: str) -> None:
    """Some distortion terms at random signed magnitudes in [1e-323, 1e12] (log-uniform): refused naming one
    of them, or a camera that unprojects, projects and tabulates its rays without a warning (a sweep like
    this found Mei's fold at 1e77 and OpenCV's unbounded 2-D solve)."""
    cam = CASES[model].make()
    names = _distortion(cam)

    @given(st.dictionaries(st.sampled_from(names), st.tuples(st.booleans(), st.floats(-323.0, 12.0)), min_size=1))
    @settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    def run(terms: dict) -> None:
        kw = {n: (-1.0 if neg else 1.0) * 10.0**e for n, (neg, e) in terms.items()}
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            try:
                c = cam.replace(**kw)
            except (ValueError, TypeError) as exc:
                assert type(exc) in (ValueError, TypeError) and any(n in str(exc) for n in kw), repr(exc)
                return
            _exercise(c)
            c.scaled(0.03).rays()

    run()


def test_the_issues_subnormal_opencv_terms() -> None:
    """k6 = 5e-324 (or 1e-310) used to raise LinAlgError from the companion matrix of its polynomials."""
    base = dict(width=1280, height=960, fx=702.4, fy=701.9, cx=640.3, cy=479.6, k1=-0.25, k2=0.08, k3=-0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for name in ("k3", "k4", "k5", "k6"):
            ref = camgeo.OpenCV(**{**base, name: 0.0})
            for tiny in (5e-324, 1e-310, -1e-310):
                cam = camgeo.OpenCV(**{**base, name: tiny})
                assert cam.r_max == ref.r_max or math.isclose(cam.r_max, ref.r_max, rel_tol=1e-15)
                _same_where_in_range(cam, ref)


def test_mei_folds_beyond_1e15_are_capped() -> None:
    """A tiny negative k2 folds Mei's radial factor at r ~ |k2|^(-1/4) (1e77 for k2 = -1e-306), where its
    polynomial overflows: unprojection raised "MonotoneInverse needs f increasing and finite".  The fold is
    taken at r = 1e15, and the camera equals the one with k2 = 0 on everything an image shows."""
    base = CASES["mei"].make()
    for kw in ({"xi": 4.3e-211, "k1": 4.08e-39, "k2": -1.6e-306, "p1": 0.0, "p2": 0.0},
               {"xi": 1.53e-162, "k1": 7.515e8, "k2": -6.97e-249, "p1": 7.9e-179, "p2": 0.0},
               {"k1": 0.05, "k2": -1e-250}):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            cam = base.replace(**kw)
            assert cam.r_max == 1e15
            _exercise(cam)
            cam.scaled(0.03).rays()
            assert_far_pixels_resolved(cam, 43)
            _same_where_in_range(cam, cam.replace(k2=0.0))
