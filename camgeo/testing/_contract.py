"""The camera contract as plain assertion functions on one camera and explicit inputs.

Each ``assert_*`` function checks one promise of :class:`~camgeo.CameraModel` for the inputs it is
given and raises ``AssertionError`` (a sentence saying what broke) otherwise.  The hypothesis
runner (:mod:`camgeo.testing._checks`) draws the inputs; the project's own battery
(``tests/test_camera_battery.py``) calls the same functions with its fixed grids, so the public
contract and the battery cannot drift apart.  Conventions: points ``(..., 3)`` in the camera
frame (x right, y down, z forward), pixels ``(..., 2)`` with the top-left pixel's centre at
``(0, 0)``, angles in radians.
"""

from __future__ import annotations

import copy
import json
import math
import pickle
from functools import partial
from typing import Any, Callable, Optional, Sequence, Tuple, Type

import numpy as np

from ..cameras.base import INVALID_PIXEL, CameraModel, camera_from_dict

__all__: list[str] = []


def _torch() -> Any:
    try:
        import torch
    except ImportError:  # torch is optional: the Torch halves of the checks are skipped
        return None
    return torch


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle (radians) between vectors ``(..., 3)``, accurate for tiny angles."""
    cross = np.linalg.norm(np.cross(a, b), axis=-1)
    return np.arctan2(cross, np.sum(a * b, axis=-1))


def _raises(exc: Type[BaseException], word: str, fn: Callable[[], Any], what: str) -> None:
    """``fn()`` raises ``exc`` whose message names ``word``."""
    try:
        fn()
    except exc as e:
        assert word in str(e), f"{what}: {type(e).__name__} does not name {word!r}: {e}"
        return
    except Exception as e:  # noqa: BLE001 - the wrong kind of error is a failure of the contract
        raise AssertionError(f"{what}: expected {exc.__name__} naming {word!r}, got {type(e).__name__}: {e}") from e
    raise AssertionError(f"{what}: expected {exc.__name__} naming {word!r}, nothing was raised")


# ------------------------------------------------------------------ shapes and dtypes
def assert_batch_shapes(cam: CameraModel, points: np.ndarray, shape: Tuple[int, ...]) -> None:
    """``points`` (valid, float64, ``(n, 3)`` with ``n >= prod(shape)``) reshaped to ``shape``: results have
    the batch shape, boolean masks, are all valid, and equal the results of the flat batch."""
    n = int(np.prod(shape)) if shape else 1
    pts = np.asarray(points, dtype=np.float64)[:n].reshape(*shape, 3)
    uv, ok = cam.project(pts)
    assert uv.shape == (*shape, 2) and ok.shape == shape, f"project of {shape} points gave {uv.shape}, {ok.shape}"
    assert ok.dtype == np.bool_, f"project's valid mask has dtype {ok.dtype}, not bool"
    assert ok.all(), "points of the valid domain were projected invalid"
    rays, rok = cam.unproject(uv)
    assert rays.shape == (*shape, 3) and rok.shape == shape, f"unproject of {shape} pixels gave {rays.shape}"
    assert rok.dtype == np.bool_ and rok.all(), "pixels of valid points were unprojected invalid"
    flat_uv, _ = cam.project(pts.reshape(-1, 3))
    np.testing.assert_array_equal(flat_uv.reshape(uv.shape), uv, err_msg="batching changed the pixels")


def assert_inputs_kept(cam: CameraModel, points: np.ndarray) -> None:
    """project / unproject do not modify their inputs (a NaN row included) and accept Python lists."""
    pts = np.array(points, dtype=np.float64).reshape(-1, 3)
    pts[0] = np.nan
    keep = pts.copy()
    uv, _ = cam.project(pts)
    np.testing.assert_array_equal(pts, keep, err_msg="project modified its input")
    uv_keep = uv.copy()
    cam.unproject(uv)
    np.testing.assert_array_equal(uv, uv_keep, err_msg="unproject modified its input")
    luv, lok = cam.project([[0.0, 0.0, 1.0]])
    assert isinstance(luv, np.ndarray) and luv.dtype == np.float64 and bool(lok[0]), "a list of points is refused"


def assert_dtypes(cam: CameraModel, points: np.ndarray, device: str = "cpu") -> None:
    """NumPy float32 / float64 and (with torch) Torch float32 / float64 on ``device`` come back in kind."""
    for dtype in (np.float32, np.float64):
        uv, ok = cam.project(np.asarray(points).astype(dtype))
        assert isinstance(uv, np.ndarray) and uv.dtype == dtype and ok.dtype == np.bool_, \
            f"project of {np.dtype(dtype).name} points gave {type(uv).__name__} {getattr(uv, 'dtype', '')}"
        rays, rok = cam.unproject(uv)
        assert isinstance(rays, np.ndarray) and rays.dtype == dtype and rok.dtype == np.bool_, \
            f"unproject of {np.dtype(dtype).name} pixels gave {getattr(rays, 'dtype', '')}"
    torch = _torch()
    if torch is None:
        return
    for tdt in (torch.float32, torch.float64):
        pts = torch.as_tensor(np.asarray(points), dtype=tdt, device=device)
        uv, ok = cam.project(pts)
        assert isinstance(uv, torch.Tensor) and uv.dtype == tdt and uv.device == pts.device, f"project: {tdt} lost"
        assert ok.dtype == torch.bool and ok.device == pts.device and bool(ok.all()), "valid Torch points invalid"
        rays, rok = cam.unproject(uv)
        assert isinstance(rays, torch.Tensor) and rays.dtype == tdt and rays.device == pts.device, "unproject lost it"
        assert rok.dtype == torch.bool and bool(rok.all()), "Torch pixels of valid points unprojected invalid"


# --------------------------------------------------------------------- geometry
def assert_unit_rays(cam: CameraModel, uv: np.ndarray, atol: float = 1e-12) -> None:
    """Valid rays of the pixels ``uv`` are unit vectors; invalid ones are the zero sentinel."""
    rays, ok = cam.unproject(np.asarray(uv, dtype=np.float64))
    assert np.isfinite(rays).all(), "unproject returned non-finite rays"
    norms = np.linalg.norm(rays[ok], axis=-1)
    if norms.size:
        worst = float(np.abs(norms - 1.0).max())
        assert worst <= atol, f"valid rays are not unit vectors: | |ray| - 1 | up to {worst:.3g}"
    np.testing.assert_array_equal(rays[~ok], 0.0, err_msg="invalid rays are not the (0, 0, 0) sentinel")


def assert_principal_axis(cam: CameraModel) -> None:
    """The optical axis +z projects onto the principal point and back."""
    uv0, ok0 = cam.project(np.array([0.0, 0.0, 1.0]))
    assert bool(ok0), "the optical axis is not valid"
    np.testing.assert_allclose(uv0, [cam.cx, cam.cy], atol=1e-9, err_msg="+z does not land on (cx, cy)")
    ray, rok = cam.unproject(uv0)
    assert bool(rok) and float(angle_between(ray, np.array([0.0, 0.0, 1.0]))) < 1e-12, "(cx, cy) is not +z"


def assert_round_trip_pixels(cam: CameraModel, uv: np.ndarray, tol_px: float = 1e-6) -> None:
    """``project(unproject(uv)) == uv`` for every pixel that unprojects validly."""
    uv = np.asarray(uv, dtype=np.float64)
    rays, ok = cam.unproject(uv)
    back, bok = cam.project(rays[ok])
    assert bok.all(), f"valid pixels' rays project invalid: {uv[ok][~bok][:3].tolist()}"
    if ok.any():
        err = np.linalg.norm(back - uv[ok], axis=-1)
        i = int(np.argmax(err))
        assert err[i] < tol_px, f"pixel {uv[ok][i].tolist()} comes back at {back[i].tolist()} ({err[i]:.3g} px)"


def assert_centre_valid(cam: CameraModel, uv: np.ndarray) -> None:
    """Pixels within an eighth of the smaller image side of the image centre unproject validly."""
    uv = np.asarray(uv, dtype=np.float64)
    centre = np.abs(uv - [cam.width / 2, cam.height / 2]).max(axis=-1) < min(cam.width, cam.height) / 8
    _, ok = cam.unproject(uv[centre])
    assert ok.all(), f"pixels near the image centre are invalid: {uv[centre][~ok][:3].tolist()}"


def assert_round_trip_rays(cam: CameraModel, points: np.ndarray, tol_rad: float = 1e-9,
                           must: Optional[np.ndarray] = None) -> None:
    """``unproject(project(X)) == X / |X|`` wherever ``project`` says valid (``must``: where it must)."""
    pts = np.asarray(points, dtype=np.float64)
    uv, ok = cam.project(pts)
    if must is not None:
        assert ok[must].all(), f"points of the model's domain are invalid: {pts[must & ~ok][:3].tolist()}"
    rays, rok = cam.unproject(uv[ok])
    assert rok.all(), f"valid points' pixels unproject invalid: {pts[ok][~rok][:3].tolist()}"
    if ok.any():
        dirs = pts[ok] / np.linalg.norm(pts[ok], axis=-1, keepdims=True)
        err = angle_between(rays, dirs)
        i = int(np.argmax(err))
        theta = math.degrees(math.acos(max(-1.0, min(1.0, float(dirs[i, 2])))))
        assert err[i] < tol_rad, (f"point {pts[ok][i].tolist()} ({theta:.2f} deg from +z) comes back "
                                  f"{err[i]:.3g} rad off")


def assert_domain(cam: CameraModel, points: np.ndarray, max_incidence: float = math.pi) -> None:
    """No valid point lies farther than ``max_incidence`` (radians) from +z (90 degrees: nothing behind a
    perspective camera is valid); valid points behind the camera round-trip (they are not mirrored)."""
    pts = np.asarray(points, dtype=np.float64)
    uv, ok = cam.project(pts)
    theta = angle_between(pts, np.broadcast_to([0.0, 0.0, 1.0], pts.shape))
    bad = ok & (theta > max_incidence + 1e-12)
    assert not bad.any(), (f"point {pts[bad][0].tolist()} ({math.degrees(float(theta[bad][0])):.2f} deg from +z) "
                           f"is valid beyond the domain's {math.degrees(max_incidence):.1f} deg")
    behind = ok & (pts[..., 2] < 0)
    if behind.any():
        assert_round_trip_rays(cam, pts[behind])


def assert_float32(cam: CameraModel, uv: np.ndarray, rel: float = 2e-5) -> None:
    """float32 unproject / project agree with float64 within float32's precision.

    Where both precisions say valid, the float32 ray is within ``rel`` (radians, about 300 float32
    roundoffs) of the float64 one, and the float32 pixel of a float64-valid ray within
    ``rel * (|uv - c| + f)``: a bound in units of the pixel's own magnitude, not a tuned number.
    """
    uv64 = np.asarray(uv, dtype=np.float64)
    r64, ok64 = cam.unproject(uv64)
    r32, ok32 = cam.unproject(uv64.astype(np.float32))
    assert r32.dtype == np.float32, "float32 pixels gave float64 rays"
    both = ok64 & ok32
    if both.any():
        err = angle_between(r32[both].astype(np.float64), r64[both])
        i = int(np.argmax(err))
        assert err[i] <= rel, f"float32 ray of pixel {uv64[both][i].tolist()} is {err[i]:.3g} rad off float64's"
    p64, pok64 = cam.project(r64[ok64])
    p32, pok32 = cam.project(r64[ok64].astype(np.float32))
    assert p32.dtype == np.float32, "float32 rays gave float64 pixels"
    both = pok64 & pok32
    if both.any():
        scale = np.abs(p64[both] - [cam.cx, cam.cy]).max(axis=-1) + max(cam.fx, cam.fy)
        err = np.abs(p32[both].astype(np.float64) - p64[both]).max(axis=-1) / scale
        i = int(np.argmax(err))
        assert err[i] <= rel, f"float32 pixel of ray {r64[ok64][both][i].tolist()} is {err[i]:.3g} (relative) off"


def assert_numpy_torch_agree(cam: CameraModel, points: np.ndarray, uv: np.ndarray, rtol: float = 1e-12) -> None:
    """NumPy and Torch float64 give the same validity and values (relative ``rtol``); no-op without torch."""
    torch = _torch()
    if torch is None:
        return
    pts = np.asarray(points, dtype=np.float64)
    uv_np, ok_np = cam.project(pts)
    uv_t, ok_t = cam.project(torch.from_numpy(pts))
    np.testing.assert_array_equal(ok_t.numpy(), ok_np, err_msg="NumPy and Torch disagree on valid points")
    np.testing.assert_allclose(uv_t.numpy(), uv_np, rtol=rtol, atol=rtol, err_msg="NumPy / Torch pixels differ")
    q = np.asarray(uv, dtype=np.float64)
    r_np, rok_np = cam.unproject(q)
    r_t, rok_t = cam.unproject(torch.from_numpy(q))
    np.testing.assert_array_equal(rok_t.numpy(), rok_np, err_msg="NumPy and Torch disagree on valid pixels")
    np.testing.assert_allclose(r_t.numpy(), r_np, rtol=rtol, atol=rtol, err_msg="NumPy / Torch rays differ")


def assert_gradients(cam: CameraModel, points: np.ndarray) -> None:
    """``torch.autograd.gradcheck`` of project and unproject (float64) at valid ``points`` well inside
    the domain, and finite gradients when invalid entries (NaN, zero) share the batch; no-op without torch."""
    torch = _torch()
    if torch is None:
        return
    pts = torch.from_numpy(np.asarray(points, dtype=np.float64)).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda p: cam.project(p)[0], (pts,), eps=1e-6, atol=1e-5, rtol=1e-4)
    uv, ok = cam.project(np.asarray(points, dtype=np.float64))
    assert ok.all(), "gradient points must be valid"
    uv_t = torch.from_numpy(uv).requires_grad_(True)
    assert torch.autograd.gradcheck(lambda q: cam.unproject(q)[0], (uv_t,), eps=1e-6, atol=1e-5, rtol=1e-4)
    mixed = torch.from_numpy(np.concatenate([np.asarray(points), [[np.nan, 0.0, 1.0], [0.0, 0.0, 0.0]]]))
    mixed.requires_grad_(True)
    out, _ = cam.project(mixed)
    out.sum().backward()
    assert torch.isfinite(mixed.grad).all(), "project's gradient is not finite next to invalid points"
    q = torch.from_numpy(np.concatenate([uv, [[np.nan, 0.0]]])).requires_grad_(True)
    rays, _ = cam.unproject(q)
    rays.sum().backward()
    assert torch.isfinite(q.grad).all(), "unproject's gradient is not finite next to invalid pixels"


# ----------------------------------------------------------------- invalid input
def assert_sentinels(cam: CameraModel, good_points: np.ndarray, dirs: np.ndarray, far_uv: np.ndarray) -> None:
    """NaN / inf / zero points and NaN / inf pixels are invalid with the sentinels (uv = -1, rays = 0)
    and leave their neighbours alone; over any directions ``dirs`` and far pixels ``far_uv`` every
    invalid entry carries the sentinel and every value is finite."""
    good = np.asarray(good_points, dtype=np.float64).reshape(-1, 3)
    bad = np.array([[np.nan, 0.0, 1.0], [0.0, np.inf, 1.0], [0.0, 0.0, -np.inf], [0.0, 0.0, 0.0], [np.nan] * 3])
    uv, ok = cam.project(np.concatenate([good, bad]))
    k = len(good)
    assert ok[:k].all() and not ok[k:].any(), f"NaN / inf / zero points: valid = {ok[k:].tolist()}"
    assert np.isfinite(uv).all(), "project returned non-finite pixels"
    np.testing.assert_array_equal(uv[k:], INVALID_PIXEL, err_msg="invalid points do not carry uv = -1")
    np.testing.assert_array_equal(uv[:k], cam.project(good)[0], err_msg="invalid entries changed their neighbours")
    q = np.array([[cam.cx, cam.cy], [np.nan, 1.0], [1.0, np.inf], [-np.inf, np.nan]])
    rays, rok = cam.unproject(q)
    assert rok.tolist() == [True, False, False, False] and np.isfinite(rays).all(), f"NaN pixels: valid = {rok}"
    np.testing.assert_array_equal(rays[1:], 0.0, err_msg="NaN pixels do not carry the zero ray")
    uv, ok = cam.project(np.asarray(dirs, dtype=np.float64))
    assert np.isfinite(uv).all(), "project returned non-finite pixels"
    np.testing.assert_array_equal(uv[~ok], INVALID_PIXEL, err_msg="an invalid point does not carry uv = -1")
    assert_unit_rays(cam, far_uv)


def assert_bad_arrays_refused(cam: CameraModel) -> None:
    """Integer / boolean arrays are a TypeError and a wrong last dimension a ValueError, naming the argument."""
    arrays: list[Any] = [np.zeros((3, 3), dtype=d) for d in (np.int64, np.int32, np.bool_)]
    torch = _torch()
    if torch is not None:
        arrays.append(torch.zeros((3, 3), dtype=torch.int64))
    for a in arrays:
        _raises(TypeError, "points", partial(cam.project, a), f"project of {a.dtype} points")
        _raises(TypeError, "uv", partial(cam.unproject, a[:, :2]), f"unproject of {a.dtype} pixels")
    for shape in [(3, 2), (4,), (), (2, 4)]:
        _raises(ValueError, "points", partial(cam.project, np.ones(shape)), f"project of shape {shape}")
    for shape in [(3, 3), (1,), (), (2, 1)]:
        _raises(ValueError, "uv", partial(cam.unproject, np.ones(shape)), f"unproject of shape {shape}")


# ------------------------------------------------------------ object behaviour
def assert_dict_round_trip(cam: CameraModel, points: np.ndarray) -> None:
    """``to_dict`` holds the model, the size and every parameter (exactly); through JSON and
    ``camera_from_dict`` it gives an equal camera (type, hash, projection)."""
    d = cam.to_dict()
    assert d["model"] == cam.model and d["width"] == cam.width and d["height"] == cam.height, f"to_dict: {d}"
    missing = [n for n in cam.param_names if n not in d["params"]]
    assert not missing, f"to_dict() drops parameter(s) {missing}"
    for n in cam.param_names:
        assert d["params"][n] == getattr(cam, n), f"to_dict() holds {n} = {d['params'][n]!r}, not {getattr(cam, n)!r}"
    again = camera_from_dict(json.loads(json.dumps(d)))
    assert type(again) is type(cam), f"camera_from_dict gave a {type(again).__name__}"
    assert again == cam and hash(again) == hash(cam), f"camera_from_dict(to_dict()) gave {again!r}"
    pts = np.asarray(points, dtype=np.float64)
    np.testing.assert_array_equal(again.project(pts)[0], cam.project(pts)[0], err_msg="the copy projects elsewhere")


def assert_copies(cam: CameraModel, points: np.ndarray) -> None:
    """pickle, deepcopy and copy give equal cameras; cameras are immutable; ``replace`` makes a new
    camera that compares unequal."""
    pts = np.asarray(points, dtype=np.float64)
    for how, other in (("pickle", pickle.loads(pickle.dumps(cam))), ("deepcopy", copy.deepcopy(cam)),
                       ("copy", copy.copy(cam))):
        assert other == cam and type(other) is type(cam) and hash(other) == hash(cam), f"{how} gave {other!r}"
        np.testing.assert_array_equal(other.project(pts)[0], cam.project(pts)[0], err_msg=f"{how} projects elsewhere")
    for name in ("fx", "width"):
        _raises(AttributeError, "", partial(setattr, cam, name, 3), f"setting {name}")
    params = cam.params
    params["fx"] = 1.0
    assert cam.fx != 1.0 and cam.params["fx"] == cam.fx, "params is not a copy"
    d = cam.to_dict()
    d["params"]["fx"] = 1.0
    assert cam.fx != 1.0, "to_dict() is not a copy"
    other = cam.replace(fx=cam.fx * 1.5)
    assert other.fx == cam.fx * 1.5 and other.fy == cam.fy and other != cam, "replace(fx=...) is equal"
    assert cam.replace() == cam, "replace() without changes is not equal"
    assert isinstance(repr(cam), str) and type(cam).__name__ in repr(cam), f"repr {cam!r} does not name the class"
    _raises(TypeError, "no_such_parameter", lambda: cam.replace(no_such_parameter=1.0), "replace(no_such_parameter=)")


def assert_validation(cam: CameraModel, names: Sequence[str] = ()) -> None:
    """Bad parameters are refused naming the parameter: fx of 0, negative, NaN or inf (also through
    ``camera_from_dict``), NaN for each of ``names``, sizes of 0 or 2.5, an unknown parameter."""
    for value in (0.0, -10.0, float("nan"), float("inf")):
        _raises(ValueError, "fx", partial(cam.replace, fx=value), f"replace(fx={value})")
        d = cam.to_dict()
        d["params"]["fx"] = value
        _raises(ValueError, "fx", partial(camera_from_dict, d), f"camera_from_dict with fx={value}")
    for name in names:
        _raises(ValueError, name, partial(cam.replace, **{name: float("nan")}), f"replace({name}=nan)")
    _raises(ValueError, "width", lambda: cam.replace(width=0), "replace(width=0)")
    _raises(TypeError, "height", lambda: cam.replace(height=2.5), "replace(height=2.5)")
    d = cam.to_dict()
    d["params"]["bogus"] = 1.0
    _raises(TypeError, "bogus", lambda: camera_from_dict(d), "camera_from_dict with an unknown parameter")


# ------------------------------------------------------------------ the image
def assert_scaled(cam: CameraModel, points: np.ndarray, s: float, sy: Optional[float] = None) -> None:
    """``cam.scaled(s, sy)`` is the camera of the resized image: size ``round(W s) x round(H sy)`` and
    pixels ``(uv + 0.5) * (s, sy) - 0.5`` for valid ``points`` (valid in both)."""
    sc = cam.scaled(s, sy)
    syy = s if sy is None else sy
    assert type(sc) is type(cam), f"scaled() gave a {type(sc).__name__}"
    assert sc.size == (max(1, round(cam.width * s)), max(1, round(cam.height * syy))), f"scaled size {sc.size}"
    pts = np.asarray(points, dtype=np.float64)
    uv, ok = cam.project(pts)
    uv2, ok2 = sc.project(pts)
    assert ok.all() and ok2.all(), "valid points are invalid in the scaled camera"
    want = (uv + 0.5) * [s, syy] - 0.5
    tol = 1e-9 * max(max(cam.size) * max(s, syy, 1.0), float(np.abs(want).max(initial=0.0)))
    err = np.abs(uv2 - want).max(axis=-1)
    assert (err <= tol).all(), f"scaled({s}, {sy}) moves pixels by up to {err.max():.3g} px"


def assert_cropped(cam: CameraModel, points: np.ndarray, left: int, top: int, width: int, height: int) -> None:
    """``cam.cropped(...)`` is the camera of the sub-image: pixels shift by ``(left, top)`` inside the
    crop and rays stay (an ERP's longitude window may wrap outside it)."""
    cr = cam.cropped(left, top, width, height)
    assert type(cr) is type(cam) and cr.size == (width, height), f"cropped() gave {cr!r}"
    pts = np.asarray(points, dtype=np.float64)
    uv, _ = cam.project(pts)
    uv2, _ = cr.project(pts)
    inside = cr.contains(uv - [left, top]) & cam.contains(uv)
    tol = 1e-9 * max(cam.size)
    np.testing.assert_allclose(uv2[inside], (uv - [left, top])[inside], rtol=0, atol=tol,
                               err_msg="cropped() moves pixels")
    rays, _ = cam.unproject(uv)
    rays2, _ = cr.unproject(uv - [left, top])
    np.testing.assert_allclose(rays2[inside], rays[inside], atol=1e-12, err_msg="cropped() changes rays")


def assert_contains(cam: CameraModel, uv: np.ndarray, margin: float = 0.0) -> None:
    """``contains(uv, margin)`` is the image rectangle ``[-0.5, W-0.5] x [-0.5, H-0.5]`` shrunk by ``margin``."""
    q = np.asarray(uv, dtype=np.float64)
    got = cam.contains(q, margin=margin)
    lo = -0.5 + margin
    want = (q[..., 0] >= lo) & (q[..., 0] <= cam.width - 0.5 - margin) & (q[..., 1] >= lo) \
        & (q[..., 1] <= cam.height - 0.5 - margin)
    assert got.shape == q.shape[:-1] and got.dtype == np.bool_, f"contains() gave {got.shape} {got.dtype}"
    bad = got != want
    assert not bad.any(), f"contains({q[bad][0].tolist()}, margin={margin}) = {bool(got[bad][0])}"


def _grid(cam: CameraModel, n: int) -> np.ndarray:
    us = np.round(np.linspace(0, cam.width - 1, n))
    vs = np.round(np.linspace(0, cam.height - 1, n))
    uu, vv = np.meshgrid(us, vs)
    return np.stack([uu.ravel(), vv.ravel()], axis=-1)


def assert_fov(cam: CameraModel, samples: int = 401) -> None:
    """``fov()`` is sane: positive extents up to 2 pi (max_angle up to pi), above every valid pixel's
    incidence (up to its sampling), and the horizontal extent covers the principal row's two edges."""
    fov = cam.fov(samples=samples)
    assert 0 < fov.horizontal <= 2 * math.pi + 1e-9 and 0 < fov.vertical <= 2 * math.pi + 1e-9, f"fov {fov}"
    assert 0 < fov.max_angle <= math.pi + 1e-9, f"fov().max_angle = {fov.max_angle}"
    rays, ok = cam.unproject(_grid(cam, 31))
    theta = np.arccos(np.clip(rays[ok][:, 2], -1, 1))
    step = 2.0 * max(cam.width, cam.height) / 200 / min(cam.fx, cam.fy)  # ~grid spacing in radians (upper bound)
    assert theta.max(initial=0.0) <= fov.max_angle + step, f"a pixel at {theta.max():.4f} rad > max_angle {fov}"
    edge, eok = cam.unproject(np.array([[-0.5, cam.cy], [cam.width - 0.5, cam.cy]]))
    if eok.all() and 0 <= cam.cy <= cam.height - 1:
        th = np.arccos(np.clip(edge[:, 2], -1, 1))
        assert fov.horizontal >= th.sum() - 1e-6, f"fov().horizontal {fov.horizontal} < the edges' {th.sum()}"
