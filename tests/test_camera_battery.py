"""Standard battery run over the WHOLE camera registry.

Every model registered in :func:`camgeo.list_camera_models` must have an entry in
``CASES`` (a representative camera with parameters typical of real calibrations,
plus the angular cones the tests sample from).  Models that are not written yet
are simply absent from the registry and their cases are not collected; a
registered model without a case fails ``test_every_registered_model_has_a_case``.

What is checked for every model:

* batch shapes ``()``, ``(0,)``, ``(n,)``, ``(a, b)``; framework, dtype and device kept
  (NumPy float32/64, Torch float32/64 on CPU and, when present, CUDA);
* unit-norm rays; round trips in float64 (``project(unproject(uv))`` < 1e-6 px over
  the image's valid pixel centres, ``unproject(project(X))`` < 1e-9 rad over random
  directions, beyond 90 degrees where the model's domain allows);
* float32 round trip within float32's precision (a bound derived from the condition of
  unproject and project, ``tests/float32_bounds.py``);
* NumPy and Torch float64 agree (relative 1e-12);
* ``torch.autograd.gradcheck`` of project and unproject (float64);
* NaN / inf / zero inputs -> invalid with the sentinels (uv = -1, rays = 0) and no
  NaN/inf in values or gradients; integer arrays -> TypeError; a wrong last
  dimension -> ValueError naming the argument;
* to_dict / camera_from_dict, pickling, immutability, scaled() / cropped() geometry,
  fov() sanity, bad fx -> ValueError naming fx.
"""

from __future__ import annotations

import copy
import json
import math
import pickle
from dataclasses import dataclass
from typing import Any, Callable, Dict

import float32_bounds as f32
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import camgeo
from camgeo import CameraModel, camera_from_dict, list_camera_models, model_class
from camgeo.testing import _contract as contract
from camgeo.testing import model_spec

try:
    import torch
except ImportError:  # pragma: no cover - torch is part of the test extra
    torch = None

requires_torch = pytest.mark.skipif(torch is None, reason="torch is not installed")

DEG = math.pi / 180.0

@dataclass(frozen=True)
class Case:
    """A representative camera of one model and the cones the battery samples.

    ``must_deg``: every direction with incidence (angle from +z) below this lies in
    the model's valid domain -- the tests require ``valid`` there.
    ``probe_deg``: random directions up to this angle are projected; those the model
    reports valid must round-trip (this probes the edge of the domain).
    """

    make: Callable[[], CameraModel]
    must_deg: float
    probe_deg: float


def _case(name: str) -> Case:
    """The battery case of a registered model, from its public :class:`camgeo.testing.ModelSpec`
    (``camgeo/testing/_spec.py`` holds the built-ins' typical real calibrations; a plugin's model
    class gives its own through ``testing_spec()``)."""
    cls = model_class(name)
    spec = model_spec(cls)
    return Case(lambda: spec.make_example(cls), must_deg=spec.must_deg, probe_deg=spec.probe_deg)


def _cases() -> Dict[str, Case]:
    out = {}
    for name in list_camera_models():
        try:
            out[name] = _case(name)
        except LookupError:  # reported by test_every_registered_model_has_a_case
            pass
    return out


# Parameters typical of real calibrations (values of the kind published by OpenCV
# / Kalibr / Basalt / COLMAP / Aria calibrations; none is an identity model).
CASES: Dict[str, Case] = _cases()

MODELS = [name for name in list_camera_models() if name in CASES]


def test_every_registered_model_has_a_case() -> None:
    missing = sorted(set(list_camera_models()) - set(CASES))
    assert not missing, f"registered camera models without a camgeo.testing.ModelSpec (battery case): {missing}"


def test_registry_names_resolve() -> None:
    import camgeo.cameras

    for name in list_camera_models():
        cls = model_class(name)
        assert cls.model == name
        assert getattr(camgeo.cameras, cls.__name__) is cls  # plugin models too
        if cls.__module__.startswith("camgeo."):  # built-ins: camgeo.<ClassName>
            assert getattr(camgeo, cls.__name__) is cls


@pytest.fixture(params=MODELS)
def case(request: pytest.FixtureRequest) -> Case:
    return CASES[request.param]


@pytest.fixture
def cam(case: Case) -> CameraModel:
    return case.make()


# ------------------------------------------------------------------ helpers
def directions(n: int, max_deg: float, seed: int = 0, min_deg: float = 0.0) -> np.ndarray:
    """``n`` unit directions uniform on the spherical cap min_deg <= theta <= max_deg, float64."""
    rng = np.random.default_rng(seed)
    cmax = math.cos(min_deg * DEG)
    cmin = math.cos(min(max_deg, 180.0) * DEG)
    cz = rng.uniform(cmin, cmax, n)
    phi = rng.uniform(-math.pi, math.pi, n)
    s = np.sqrt(np.clip(1.0 - cz * cz, 0.0, None))
    return np.stack([s * np.cos(phi), s * np.sin(phi), cz], axis=-1)


def scaled_points(dirs: np.ndarray, seed: int = 1) -> np.ndarray:
    """Directions scaled by random depths (the camera is central: scale must not matter)."""
    rng = np.random.default_rng(seed)
    return dirs * rng.uniform(0.2, 30.0, dirs.shape[:-1])[..., None]


def pixel_centres(cam: CameraModel, n: int = 41) -> np.ndarray:
    """An ``n x n`` grid of pixel centres spanning the whole image, (n*n, 2) float64."""
    us = np.round(np.linspace(0, cam.width - 1, n))
    vs = np.round(np.linspace(0, cam.height - 1, n))
    uu, vv = np.meshgrid(us, vs)
    return np.stack([uu.ravel(), vv.ravel()], axis=-1)


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (radians) between vectors, accurate for tiny angles."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    dot = np.sum(a * b, axis=-1)
    return np.arctan2(cross, dot)


def valid_inner_points(cam: CameraModel, case: Case, n: int, seed: int) -> np.ndarray:
    """Directions well inside the ``must`` cone (for gradients: away from domain edges)."""
    pts = scaled_points(directions(n, 0.9 * case.must_deg, seed=seed, min_deg=1.0), seed=seed + 1)
    _, ok = cam.project(pts)
    assert ok.all()
    return pts


# ---------------------------------------------------------------- smoke/shapes
def test_smoke(cam: CameraModel) -> None:
    uv, ok = cam.project(np.array([0.01, -0.02, 1.0]))
    assert bool(ok) and uv.shape == (2,)
    # the optical axis lands on the principal point
    uv0, ok0 = cam.project(np.array([0.0, 0.0, 1.0]))
    assert bool(ok0)
    np.testing.assert_allclose(uv0, [cam.cx, cam.cy], atol=1e-9)
    contract.assert_principal_axis(cam)
    rays, rok = cam.unproject(uv)
    assert bool(rok) and rays.shape == (3,)
    assert cam.model in list_camera_models()
    assert isinstance(repr(cam), str) and type(cam).__name__ in repr(cam)


@pytest.mark.parametrize("shape", [(), (0,), (7,), (2, 3)])
def test_batch_shapes(cam: CameraModel, case: Case, shape: tuple) -> None:
    n = int(np.prod(shape)) if shape else 1
    pts = scaled_points(directions(max(n, 1), case.must_deg, seed=3))[:n].reshape(*shape, 3)
    contract.assert_batch_shapes(cam, pts.reshape(-1, 3) if n else np.zeros((0, 3)), shape)
    uv, ok = cam.project(pts)
    assert uv.shape == (*shape, 2) and ok.shape == shape and ok.dtype == np.bool_
    assert ok.all()
    rays, rok = cam.unproject(uv)
    assert rays.shape == (*shape, 3) and rok.shape == shape and rok.dtype == np.bool_
    assert rok.all()
    # batching does not change results
    flat_uv, _ = cam.project(pts.reshape(-1, 3))
    np.testing.assert_array_equal(flat_uv.reshape(uv.shape), uv)


@pytest.mark.parametrize("framework", ["numpy", pytest.param("torch", marks=requires_torch)])
def test_chunked_batches_identical(
    cam: CameraModel, case: Case, framework: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Large CPU batches are processed in chunks (camgeo.cameras.base._CHUNK): same results."""
    from camgeo.cameras import base

    pts = scaled_points(directions(60, case.probe_deg, seed=20)).reshape(3, 20, 3)
    pts[0, 0] = np.nan
    if framework == "torch":
        pts = torch.from_numpy(pts)
    uv_ref, ok_ref = cam.project(pts)
    rays_ref, rok_ref = cam.unproject(uv_ref)
    monkeypatch.setattr(base, "_CHUNK", 16)  # 60 > 2 * 16: chunked, with a ragged last chunk
    uv, ok = cam.project(pts)
    rays, rok = cam.unproject(uv_ref)
    assert tuple(uv.shape) == (3, 20, 2) and tuple(rays.shape) == (3, 20, 3) and tuple(ok.shape) == (3, 20)
    np.testing.assert_array_equal(np.asarray(ok), np.asarray(ok_ref))
    np.testing.assert_array_equal(np.asarray(rok), np.asarray(rok_ref))
    if framework == "numpy":
        np.testing.assert_array_equal(uv, uv_ref)
        np.testing.assert_array_equal(rays, rays_ref)
    else:  # Torch's vectorised kernels round the tail of a buffer differently (1 ulp)
        np.testing.assert_allclose(uv.numpy(), uv_ref.numpy(), rtol=4e-16, atol=0)
        np.testing.assert_allclose(rays.numpy(), rays_ref.numpy(), rtol=0, atol=4.5e-16)


def test_inputs_not_mutated(cam: CameraModel, case: Case) -> None:
    pts = scaled_points(directions(20, case.probe_deg, seed=4))
    pts[0] = np.nan
    keep = pts.copy()
    uv, _ = cam.project(pts)
    np.testing.assert_array_equal(pts, keep)
    uv_keep = uv.copy()
    cam.unproject(uv)
    np.testing.assert_array_equal(uv, uv_keep)
    contract.assert_inputs_kept(cam, pts)


def test_dtypes_contract(cam: CameraModel, case: Case) -> None:
    contract.assert_dtypes(cam, scaled_points(directions(8, case.must_deg, seed=23)))


def test_battery_runs_every_contract_assertion() -> None:
    """The public contract (camgeo.testing) and this battery share their assertion functions: every
    ``assert_*`` of ``camgeo/testing/_contract.py`` is called here, so the two cannot drift apart."""
    import inspect
    import sys

    names = {n for n, f in vars(contract).items() if n.startswith("assert_") and inspect.isfunction(f)}
    source = inspect.getsource(sys.modules[__name__])
    missing = sorted(n for n in names if f"contract.{n}(" not in source)
    assert not missing, f"contract assertions the battery does not run: {missing}"


def test_python_lists_accepted(cam: CameraModel) -> None:
    uv, ok = cam.project([[0.0, 0.0, 1.0]])
    assert isinstance(uv, np.ndarray) and uv.dtype == np.float64 and bool(ok[0])


# ---------------------------------------------------------- dtype / framework
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_numpy_dtype_preserved(cam: CameraModel, case: Case, dtype: Any) -> None:
    pts = scaled_points(directions(16, case.must_deg, seed=5)).astype(dtype)
    uv, ok = cam.project(pts)
    assert isinstance(uv, np.ndarray) and uv.dtype == dtype and ok.dtype == np.bool_
    rays, rok = cam.unproject(uv)
    assert isinstance(rays, np.ndarray) and rays.dtype == dtype and rok.dtype == np.bool_


@requires_torch
@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_torch_dtype_device_preserved(cam: CameraModel, case: Case, dtype: str, device: str) -> None:
    tdt = getattr(torch, dtype)
    pts = torch.as_tensor(scaled_points(directions(16, case.must_deg, seed=6)), dtype=tdt, device=device)
    uv, ok = cam.project(pts)
    assert isinstance(uv, torch.Tensor) and uv.dtype == tdt and uv.device == pts.device
    assert ok.dtype == torch.bool and ok.device == pts.device and bool(ok.all())
    rays, rok = cam.unproject(uv)
    assert isinstance(rays, torch.Tensor) and rays.dtype == tdt and rays.device == pts.device
    assert rok.dtype == torch.bool and bool(rok.all())


# ----------------------------------------------------------------- accuracy
def test_rays_are_unit(cam: CameraModel) -> None:
    rays, ok = cam.unproject(pixel_centres(cam))
    assert ok.any()
    contract.assert_unit_rays(cam, pixel_centres(cam))  # |ray| = 1 within 1e-12, invalid rays 0


def test_roundtrip_pixels_float64(cam: CameraModel) -> None:
    """project(unproject(uv)) == uv over every valid pixel centre of a 41x41 grid."""
    uv = pixel_centres(cam)
    rays, ok = cam.unproject(uv)
    # the central region of every camera is in its domain
    centre = np.abs(uv - [cam.width / 2, cam.height / 2]).max(axis=-1) < min(cam.width, cam.height) / 8
    assert ok[centre].all()
    contract.assert_centre_valid(cam, uv)
    contract.assert_round_trip_pixels(cam, uv, tol_px=1e-6)  # valid pixels project back valid, < 1e-6 px


def test_roundtrip_directions_float64(cam: CameraModel, case: Case) -> None:
    """unproject(project(X)) == X / |X| over random directions (beyond 90 deg where valid)."""
    must = directions(400, case.must_deg, seed=7)
    dirs = np.concatenate([must, directions(400, case.probe_deg, seed=8)])
    # every must direction valid; valid ones unproject valid and within 1e-9 rad
    contract.assert_round_trip_rays(cam, scaled_points(dirs), tol_rad=1e-9, must=np.arange(len(dirs)) < len(must))


@given(
    u=st.floats(0.0, 1.0, allow_nan=False),
    phi=st.floats(-math.pi, math.pi, allow_nan=False),
    depth=st.floats(1e-3, 1e4, allow_nan=False),
)
@settings(max_examples=40, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_roundtrip_property(cam: CameraModel, case: Case, u: float, phi: float, depth: float) -> None:
    """Hypothesis: any direction inside the ``must`` cone, at any depth, round-trips."""
    theta = u * case.must_deg * DEG
    d = np.array([math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)])
    uv, ok = cam.project(d * depth)
    assert bool(ok)
    ray, rok = cam.unproject(uv)
    assert bool(rok)
    assert angle_between(ray, d) < 1e-9


def test_roundtrip_float32(cam: CameraModel) -> None:
    """float32 unproject, project and their round trip are within float32's precision.

    Every bound is derived, not tuned (tests/float32_bounds.py): the float32 rays of the
    pixel grid are within ``K_CAMERA`` unit roundoffs of the unprojection's condition of
    the float64 rays; their float32 projection is within ``K_CAMERA`` unit roundoffs of
    the projection's condition of the float64 projection of the same rays; so
    ``project(unproject(uv))`` is within the sum: the ray error times the projection's
    ``|d uv / d ray|``, plus the projection's own bound.  Validity agrees with float64
    away from validity boundaries.
    """
    k_u = f32.K_CAMERA * f32.U32
    uv = pixel_centres(cam).astype(np.float32)  # integers: exact in float32
    rays, ok = cam.unproject(uv)
    assert rays.dtype == np.float32
    rays64, ok64, r_scale, edge = f32.sensitivity(lambda c, q: c.unproject(q), cam, uv)
    assert edge.mean() < 0.02
    np.testing.assert_array_equal(ok[~edge], ok64[~edge])
    both = ok & ok64 & ~edge
    f32.assert_within(rays[both], rays64[both], r_scale[both], what="rays")
    # |rays64| = 1, so the norm is off by at most the ray error
    norm_err = np.abs(np.linalg.norm(rays[both].astype(np.float64), axis=-1) - 1.0)
    assert (norm_err <= k_u * np.linalg.norm(r_scale[both], axis=-1)).all()
    back, bok = cam.project(rays[both])
    assert back.dtype == np.float32
    uvr64, bok64, p_scale, bedge = f32.sensitivity(lambda c, p: c.project(p), cam, rays[both])
    assert bok64.all() and not bedge.any(), "float32 rays of valid pixels must lie well inside the domain"
    np.testing.assert_array_equal(bok, bok64)
    f32.assert_within(back, uvr64, p_scale, what="pixels of float32 rays")
    jac = f32.abs_jacobian(lambda c, p: c.project(p), cam, rays64[both])
    bound = np.einsum("...ij,...j->...i", jac, r_scale[both]) + p_scale
    f32.assert_within(back, uv[both].astype(np.float64), bound, what="round trip pixels")
    contract.assert_float32(cam, pixel_centres(cam))  # the public contract's (looser, derivative-free) bound


@requires_torch
def test_numpy_torch_agree_float64(cam: CameraModel, case: Case) -> None:
    pts = scaled_points(directions(300, case.probe_deg, seed=9))
    uv_np, ok_np = cam.project(pts)
    uv_t, ok_t = cam.project(torch.from_numpy(pts))
    np.testing.assert_array_equal(ok_t.numpy(), ok_np)
    np.testing.assert_allclose(uv_t.numpy(), uv_np, rtol=1e-12, atol=1e-12)
    uv = pixel_centres(cam, 25)
    r_np, rok_np = cam.unproject(uv)
    r_t, rok_t = cam.unproject(torch.from_numpy(uv))
    np.testing.assert_array_equal(rok_t.numpy(), rok_np)
    np.testing.assert_allclose(r_t.numpy(), r_np, rtol=1e-12, atol=1e-12)
    contract.assert_numpy_torch_agree(cam, pts, uv)


@requires_torch
def test_gradcheck_project(cam: CameraModel, case: Case) -> None:
    """gradcheck of project at 6 inner points and of unproject at their pixels; finite gradients
    next to NaN / zero entries (camgeo.testing's gradients property)."""
    contract.assert_gradients(cam, valid_inner_points(cam, case, 6, seed=10))


@requires_torch
def test_gradcheck_unproject(cam: CameraModel, case: Case) -> None:
    pts = valid_inner_points(cam, case, 6, seed=11)
    uv, _ = cam.project(pts)
    uv_t = torch.from_numpy(uv).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda q: cam.unproject(q)[0], (uv_t,), eps=1e-6, atol=1e-5, rtol=1e-4)


# ------------------------------------------------------------- invalid input
def test_nan_inf_zero_points_invalid(cam: CameraModel, case: Case) -> None:
    good = scaled_points(directions(4, case.must_deg, seed=12))
    bad = np.array(
        [[np.nan, 0.0, 1.0], [0.0, np.inf, 1.0], [0.0, 0.0, -np.inf], [0.0, 0.0, 0.0], [np.nan] * 3]
    )
    pts = np.concatenate([good, bad])
    uv, ok = cam.project(pts)
    assert ok[:4].all() and not ok[4:].any()
    assert np.isfinite(uv).all()
    np.testing.assert_array_equal(uv[4:], camgeo.INVALID_PIXEL)
    # neighbours of invalid entries are unaffected
    np.testing.assert_array_equal(uv[:4], cam.project(good)[0])


def test_nan_pixels_invalid(cam: CameraModel) -> None:
    uv = np.array([[cam.cx, cam.cy], [np.nan, 1.0], [1.0, np.inf], [-np.inf, np.nan]])
    rays, ok = cam.unproject(uv)
    assert ok.tolist() == [True, False, False, False]
    assert np.isfinite(rays).all()
    np.testing.assert_array_equal(rays[1:], 0.0)


def test_invalid_sentinels_everywhere(cam: CameraModel) -> None:
    """Far outside the image and behind the camera: whatever is invalid carries the sentinels
    (finite values, uv = -1, rays 0, valid rays unit within 1e-12)."""
    pts = directions(2000, 180.0, seed=13)
    far = np.random.default_rng(14).uniform(-20, 20, (2000, 2)) * [cam.width, cam.height]
    contract.assert_sentinels(cam, scaled_points(directions(4, 30.0, seed=12)), pts, far)


def test_domain(cam: CameraModel) -> None:
    """Nothing beyond the model's documented domain (ModelSpec.max_incidence_deg) is valid; behind-camera
    points that are valid are not mirrored."""
    contract.assert_domain(cam, scaled_points(directions(2000, 180.0, seed=21)),
                           math.radians(model_spec(cam).max_incidence_deg))


def test_bad_arrays_refused(cam: CameraModel) -> None:
    contract.assert_bad_arrays_refused(cam)


@requires_torch
def test_gradients_finite_with_invalid_entries(cam: CameraModel, case: Case) -> None:
    pts_np = np.concatenate(
        [valid_inner_points(cam, case, 4, seed=15), [[np.nan, 0.0, 1.0], [0.0, 0.0, 0.0]]]
    )
    pts = torch.from_numpy(pts_np).requires_grad_(True)
    uv, ok = cam.project(pts)
    uv.sum().backward()
    assert torch.isfinite(pts.grad).all()
    uvq = torch.from_numpy(np.concatenate([uv.detach().numpy()[:4], [[np.nan, 0.0]]])).requires_grad_(True)
    rays, _ = cam.unproject(uvq)
    rays.sum().backward()
    assert torch.isfinite(uvq.grad).all()


@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.bool_])
def test_integer_arrays_rejected(cam: CameraModel, dtype: Any) -> None:
    with pytest.raises(TypeError, match="points"):
        cam.project(np.zeros((3, 3), dtype=dtype))
    with pytest.raises(TypeError, match="uv"):
        cam.unproject(np.zeros((3, 2), dtype=dtype))


@requires_torch
def test_integer_tensors_rejected(cam: CameraModel) -> None:
    with pytest.raises(TypeError, match="points"):
        cam.project(torch.zeros((3, 3), dtype=torch.int64))
    with pytest.raises(TypeError, match="uv"):
        cam.unproject(torch.zeros((3, 2), dtype=torch.int64))


@pytest.mark.parametrize("bad_shape", [(3, 2), (4,), (), (2, 4)])
def test_wrong_last_dim_points(cam: CameraModel, bad_shape: tuple) -> None:
    with pytest.raises(ValueError, match="points"):
        cam.project(np.ones(bad_shape))


@pytest.mark.parametrize("bad_shape", [(3, 3), (1,), (), (2, 1)])
def test_wrong_last_dim_uv(cam: CameraModel, bad_shape: tuple) -> None:
    with pytest.raises(ValueError, match="uv"):
        cam.unproject(np.ones(bad_shape))


# ---------------------------------------------------------- object behaviour
def test_dict_roundtrip(cam: CameraModel) -> None:
    d = cam.to_dict()
    assert d["model"] == cam.model and d["width"] == cam.width and d["height"] == cam.height
    again = camera_from_dict(json.loads(json.dumps(d)))
    assert again == cam and type(again) is type(cam) and hash(again) == hash(cam)
    pts = directions(10, 30.0, seed=16)
    np.testing.assert_array_equal(again.project(pts)[0], cam.project(pts)[0])
    contract.assert_dict_round_trip(cam, pts)


def test_pickle_and_copy(cam: CameraModel) -> None:
    for other in (pickle.loads(pickle.dumps(cam)), copy.deepcopy(cam), copy.copy(cam)):
        assert other == cam and type(other) is type(cam)
        pts = directions(10, 30.0, seed=17)
        np.testing.assert_array_equal(other.project(pts)[0], cam.project(pts)[0])
    contract.assert_copies(cam, directions(10, 30.0, seed=17))


def test_immutable(cam: CameraModel) -> None:
    with pytest.raises(AttributeError):
        cam.fx = 1.0  # type: ignore[misc]
    with pytest.raises(AttributeError):
        cam.width = 3  # type: ignore[misc]
    params = cam.params
    params["fx"] = 1.0
    assert cam.fx != 1.0 and cam.params["fx"] == cam.fx
    d = cam.to_dict()
    d["params"]["fx"] = 1.0
    assert cam.fx != 1.0


@pytest.mark.parametrize("s, sy", [(0.5, None), (2.0, None), (0.75, 0.5)])
def test_scaled_geometry(cam: CameraModel, case: Case, s: float, sy: Any) -> None:
    sc = cam.scaled(s, sy)
    syy = s if sy is None else sy
    assert type(sc) is type(cam)
    assert sc.size == (round(cam.width * s), round(cam.height * syy))
    pts = scaled_points(directions(50, case.must_deg, seed=18))
    uv, ok = cam.project(pts)
    uv2, ok2 = sc.project(pts)
    assert ok.all() and ok2.all()
    np.testing.assert_allclose(uv2, (uv + 0.5) * [s, syy] - 0.5, rtol=0, atol=1e-9 * max(cam.size))
    contract.assert_scaled(cam, pts, s, sy)


def test_cropped_geometry(cam: CameraModel, case: Case) -> None:
    left, top, w, h = cam.width // 4 + 3, cam.height // 4 - 7, cam.width // 2, cam.height // 2 + 5
    cr = cam.cropped(left, top, w, h)
    assert type(cr) is type(cam) and cr.size == (w, h)
    pts = scaled_points(directions(400, case.must_deg, seed=19))
    uv, _ = cam.project(pts)
    uv2, _ = cr.project(pts)
    # compared inside the crop: an ERP's 2*pi longitude window follows the image centre,
    # so outside the crop the same direction may legitimately wrap by 2*pi*fx
    inside = cr.contains(uv - [left, top])
    assert inside.sum() >= 5
    np.testing.assert_allclose(uv2[inside], (uv - [left, top])[inside], rtol=0, atol=1e-9 * max(cam.size))
    rays, _ = cam.unproject(uv)
    rays2, _ = cr.unproject(uv - [left, top])
    np.testing.assert_allclose(rays2[inside], rays[inside], atol=1e-12)
    contract.assert_cropped(cam, pts, left, top, w, h)


def test_contains(cam: CameraModel) -> None:
    uv = np.random.default_rng(22).uniform(-0.6, 1.1, (500, 2)) * [cam.width, cam.height]
    uv[:4] = [[-0.5, -0.5], [cam.width - 0.5, cam.height - 0.5], [-0.5001, 0.0], [0.0, cam.height - 0.4999]]
    for margin in (0.0, 2.5):
        contract.assert_contains(cam, uv, margin)


def test_replace(cam: CameraModel) -> None:
    other = cam.replace(fx=cam.fx * 1.5)
    assert other.fx == cam.fx * 1.5 and other.fy == cam.fy and other != cam
    with pytest.raises(TypeError):
        cam.replace(no_such_parameter=1.0)


def test_fov_sane(cam: CameraModel) -> None:
    """0 < extents <= 2 pi (max_angle <= pi); every valid pixel of a 31x31 grid below max_angle (up to
    the sampling of fov()); the horizontal extent covers the principal row's two image edges."""
    contract.assert_fov(cam, samples=401)


@pytest.mark.parametrize("value", [0.0, -10.0, float("nan"), float("inf")])
def test_bad_fx_rejected(cam: CameraModel, value: float) -> None:
    with pytest.raises(ValueError, match="fx"):
        cam.replace(fx=value)
    d = cam.to_dict()
    d["params"]["fx"] = value
    with pytest.raises(ValueError, match="fx"):
        camera_from_dict(d)


def test_validation_names_the_parameter(cam: CameraModel) -> None:
    contract.assert_validation(cam, [n for n in cam.param_names if n not in ("fx", "fy", "cx", "cy")])


def test_bad_size_rejected(cam: CameraModel) -> None:
    with pytest.raises(ValueError, match="width"):
        cam.replace(width=0)
    with pytest.raises(TypeError, match="height"):
        cam.replace(height=2.5)


def test_unknown_parameter_rejected(cam: CameraModel) -> None:
    d = cam.to_dict()
    d["params"]["bogus"] = 1.0
    with pytest.raises(TypeError, match="bogus"):
        camera_from_dict(d)
