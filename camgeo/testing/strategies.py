"""Hypothesis strategies for camera geometry: cameras of every registered model, pixels, rays,
points, rotations and ERP views.

Conventions (``DESIGN.md``): camera frame x right, y down, z forward; pixels ``(u, v)`` with the
top-left pixel's centre at ``(0, 0)``; angles in radians; rays are unit vectors; arrays are
float64 NumPy, ``(2,)`` / ``(3,)`` for one value and ``(n, 2)`` / ``(n, 3)`` with ``n=``.
"""

from __future__ import annotations

import math
from typing import Any, List, Optional, Sequence, Tuple, Type, Union

import numpy as np
from hypothesis import strategies as st

from ..cameras.base import CameraModel, list_camera_models, model_class
from ._spec import ModelSpec, model_spec

__all__ = ["cameras", "pixels", "rays", "points", "rotations", "erp_views", "model_cameras"]

ModelLike = Union[str, Type[CameraModel]]


def _classes(models: Optional[Sequence[ModelLike]]) -> List[Type[CameraModel]]:
    if models is None:
        return [model_class(n) for n in list_camera_models()]
    if isinstance(models, (str, type)):
        models = [models]
    out = [m if isinstance(m, type) and issubclass(m, CameraModel) else model_class(str(m)) for m in models]
    if not out:
        raise ValueError("models must name at least one camera model")
    return out


def _edge_radius(cls: Type[CameraModel], w: int, h: int, dist: dict, edge: float) -> Optional[float]:
    """The normalised radius of a ray ``edge`` radians from +z (in the x direction), through the model
    itself at unit focal length (``None`` where the model refuses or the ray is invalid)."""
    try:
        unit = cls(width=w, height=h, fx=1.0, fy=1.0, cx=(w - 1) / 2, cy=(h - 1) / 2, **dist)
    except ValueError:
        return None
    for k in range(8):  # the edge ray, or a smaller one where the lens' domain ends before it
        t = edge * 0.85**k
        uv, ok = unit.project(np.array([math.sin(t), 0.0, math.cos(t)]))
        r = float(uv[0]) - (w - 1) / 2
        if bool(ok) and r > 0 and math.isfinite(r):
            return r
    return None


def _short(v: float, scale: float = 0.0) -> float:
    """``v`` with 7 significant digits, as calibration files write them, and 0 below ``1e-7 * scale``: a
    camera's repr is then exact (a failing example can be typed back in), and no term is a
    denormal-sized draw like 1e-38 that no lens has."""
    return 0.0 if abs(v) < 1e-7 * scale else float(f"{v:.7g}")


def model_cameras(model: ModelLike, spec: Optional[ModelSpec] = None) -> st.SearchStrategy[CameraModel]:
    """Realistic cameras of one model (its :class:`ModelSpec`: sizes, edge field of view, distortion
    ranges); the spec's representative calibration is drawn too, and failures shrink towards it."""
    cls = model if isinstance(model, type) else model_class(model)
    spec = model_spec(cls) if spec is None else spec

    @st.composite
    def drawn(draw: Any) -> CameraModel:
        w, h = draw(st.sampled_from(list(spec.sizes)))
        dist = {k: _short(draw(st.floats(lo, hi)), max(abs(lo), abs(hi))) for k, (lo, hi) in spec.distortion.items()}
        edge = math.radians(draw(st.floats(*spec.edge_deg)))
        r = _edge_radius(cls, w, h, dist, edge)
        if r is None:
            return draw(st.nothing())
        fx = _short((w / 2) / r)
        fy = fx if spec.square_pixels else _short(fx * draw(st.floats(0.995, 1.005)))
        cx = _short((w - 1) / 2 + w * draw(st.floats(-0.02, 0.02)))
        cy = _short((h - 1) / 2 + h * draw(st.floats(-0.02, 0.02)))
        try:
            return cls(width=w, height=h, fx=fx, fy=fy, cx=cx, cy=cy, **dist)
        except ValueError:  # outside the model's domain after all
            return draw(st.nothing())

    # the representative camera first: hypothesis shrinks towards it (a readable minimal example)
    return st.one_of(st.just(spec.make_example(cls)), drawn())  # (cameras are immutable: one is enough)


def cameras(models: Optional[Sequence[ModelLike]] = None, backend: str = "numpy", dtype: Any = None,
            max_fov: Optional[float] = None) -> st.SearchStrategy[CameraModel]:
    """Valid cameras of every registered model (or of ``models``: names or classes), with realistic
    parameters (:class:`~camgeo.testing.ModelSpec`).

    Args:
        models: model names / classes; default every model of :func:`camgeo.list_camera_models`
            (plugin models included). A model without a spec is a ``LookupError`` naming it.
        backend: ``"numpy"`` (float parameters) or ``"torch"`` (tensor parameters, ``cam.to(dtype=...)``).
        dtype: the Torch dtype of the parameters (default float64); NumPy cameras take None or float64.
        max_fov: radians: only cameras whose widest field of view (twice ``fov().max_angle``) is at most this.
    """
    classes = _classes(models)
    specs = [model_spec(c) for c in classes]  # a model without a spec fails here, naming it
    if backend not in ("numpy", "torch"):
        raise ValueError(f"backend must be 'numpy' or 'torch', got {backend!r}")
    if backend == "numpy" and dtype is not None and np.dtype(dtype) != np.float64:
        raise ValueError(f"dtype: NumPy cameras hold float64 parameters, got dtype={dtype!r}")
    strat = st.one_of([model_cameras(c, s) for c, s in zip(classes, specs)])
    if max_fov is not None:
        if not (float(max_fov) > 0):
            raise ValueError(f"max_fov must be > 0 (radians), got {max_fov!r}")
        strat = strat.filter(lambda c: 2.0 * c.fov(samples=201).max_angle <= float(max_fov))
    if backend == "torch":
        import torch

        tdt = torch.float64 if dtype is None else dtype
        strat = strat.map(lambda c: c.to(dtype=tdt))
    return strat


def _many(one: st.SearchStrategy[np.ndarray], n: Optional[int], dim: int) -> st.SearchStrategy[np.ndarray]:
    if n is None:
        return one
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        raise ValueError(f"n must be a count >= 0, got {n!r}")
    return st.lists(one, min_size=n, max_size=n).map(lambda xs: np.stack(xs) if xs else np.zeros((0, dim)))


def pixels(camera: CameraModel, inside_image: bool = True, n: Optional[int] = None) -> st.SearchStrategy[np.ndarray]:
    """Pixels ``(2,)`` (``(n, 2)`` with ``n``) of ``camera``: inside the image rectangle
    ``[-0.5, W-0.5] x [-0.5, H-0.5]``, or (``inside_image=False``) anywhere within three image sizes of it."""
    w, h = camera.width, camera.height
    if inside_image:
        u, v = st.floats(-0.5, w - 0.5), st.floats(-0.5, h - 0.5)
    else:
        u, v = st.floats(-0.5 - 3 * w, 4 * w), st.floats(-0.5 - 3 * h, 4 * h)
    return _many(st.tuples(u, v).map(lambda t: np.array(t, dtype=np.float64)), n, 2)


def directions(min_deg: float = 0.0, max_deg: float = 180.0) -> st.SearchStrategy[np.ndarray]:
    """Unit vectors ``(3,)`` between ``min_deg`` and ``max_deg`` from +z (uniform in cos and azimuth)."""
    c_hi, c_lo = math.cos(math.radians(min_deg)), math.cos(math.radians(max_deg))

    def unit(t: Tuple[float, float]) -> np.ndarray:
        cz, phi = t
        s = math.sqrt(max(0.0, 1.0 - cz * cz))
        return np.array([s * math.cos(phi), s * math.sin(phi), cz])

    return st.tuples(st.floats(c_lo, c_hi), st.floats(-math.pi, math.pi)).map(unit)


def rays(camera: CameraModel, n: Optional[int] = None) -> st.SearchStrategy[np.ndarray]:
    """Unit rays ``(3,)`` (``(n, 3)``) in ``camera``'s valid domain (``project`` says valid)."""
    one = directions().filter(lambda d: bool(camera.project(d)[1]))
    return _many(one, n, 3)


def points(camera: CameraModel, depth: Tuple[float, float] = (0.1, 100.0),
           n: Optional[int] = None) -> st.SearchStrategy[np.ndarray]:
    """Points ``(3,)`` (``(n, 3)``) in ``camera``'s valid domain at a range (distance along the ray,
    metres) within ``depth``."""
    lo, hi = float(depth[0]), float(depth[1])
    if not (0 < lo <= hi and math.isfinite(hi)):
        raise ValueError(f"depth must be (low, high) with 0 < low <= high, got {depth!r}")
    one = st.tuples(rays(camera), st.floats(lo, hi)).map(lambda t: t[0] * t[1])
    return _many(one, n, 3)


def rotations() -> st.SearchStrategy[np.ndarray]:
    """Rotation matrices ``(3, 3)`` (float64, det +1): an axis on the sphere and an angle in [0, pi]."""
    from ..rotation import rotation_from_rotvec

    return st.tuples(directions(), st.floats(0.0, math.pi)).map(lambda t: rotation_from_rotvec(t[0] * t[1]))


def erp_views(augmented: bool = True) -> st.SearchStrategy[Any]:
    """:class:`camgeo.ErpView` values of real captures: pitch within +-60 degrees, roll within +-30,
    any yaw; with ``augmented`` also DAC's tangent-plane scale (0.7-1.5), in-plane rotation (+-10 degrees)
    and translation (+-0.1)."""
    from ..warping.view import ErpView

    d = math.radians
    pose = st.tuples(st.floats(-d(60), d(60)), st.floats(-d(30), d(30)), st.floats(-math.pi, math.pi))
    if not augmented:
        return pose.map(lambda p: ErpView.from_angles(pitch=p[0], roll=p[1], yaw=p[2]))
    aug = st.tuples(st.floats(0.7, 1.5), st.floats(-d(10), d(10)), st.floats(-0.1, 0.1), st.floats(-0.1, 0.1))
    return st.tuples(pose, aug).map(lambda t: ErpView.from_angles(
        pitch=t[0][0], roll=t[0][1], yaw=t[0][2], scale=t[1][0], rotation_2d=t[1][1], translation=(t[1][2], t[1][3])))
