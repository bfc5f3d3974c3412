"""Camera base class and shared conventions (the model registry, in ``_registry``, is re-exported here).

Conventions (the same in every model, see ``docs/conventions.md``):

* Camera frame: OpenCV -- x right, y down, z forward.
* Pixels: the centre of the top-left pixel is ``(0, 0)``; an image of width ``W``
  covers ``u`` in ``[-0.5, W - 0.5]``.
* ``project(points) -> (uv, valid)`` and ``unproject(uv) -> (rays, valid)``;
  rays are **unit** bearing vectors.  ``valid`` is the model's mathematical
  domain, not the image rectangle (use :meth:`CameraModel.contains`).
* Invalid entries are filled with finite sentinels that never look like real
  results: pixels ``(-1, -1)`` (outside every image) and rays ``(0, 0, 0)``
  (not a unit vector).

Adding a camera model (the checklist of ``docs/contributing.md``):

1. A ``CameraModel`` subclass in ``camgeo/cameras/<family>.py`` with ``model``
   (registry name), ``param_names`` (fx, fy, cx, cy, then the distortion terms
   in the reference's order) and ``defaults`` (terms that may be omitted).
2. ``_project_normalized`` / ``_unproject_normalized`` written with ``xp``
   functions only (NumPy and Torch alike); ``valid`` is the mathematical domain,
   stated with the formulas in the class docstring; a closed-form inverse where
   one exists, else ``camgeo.cameras._solvers``.
3. Ranges in ``_validate_params`` (ValueError naming the parameter), derived
   constants in ``_setup``; shared math from ``cameras/_common.py``, never a
   private helper of another camera module.  ``_project_normalized`` must also
   work with array parameters (batched cameras, ``cameras/_batched.py``): no
   Python ``if`` on a parameter there, and shortcuts taken for particular values
   (``_radial_only``, ...) switched off in ``_bind_constants``.
4. ``@register_model`` and an import in ``cameras/_builtin.py`` -- or, from another package,
   the ``camgeo.camera_models`` entry point (``docs/testing.md``); nothing in camgeo changes.
5. A ``camgeo.testing.ModelSpec`` (``testing/_spec.py``, or a ``testing_spec()`` classmethod):
   realistic parameters; ``check_camera_model`` then runs the contract and the battery covers
   the model; plus an oracle test (OpenCV / pycolmap where right, closed forms beyond).
6. COLMAP name and id in ``camgeo/colmap.py``; the ``models`` of each file
   format in ``camgeo/io`` that can express it.
7. A page or section in ``docs/models/`` and the class in ``docs/api/camgeo.md``.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar, Dict, Sequence, Tuple, Union

import numpy as np

from ..backend import (
    all_true,
    as_float_array,
    detach,
    is_torch,
    namespace,
    real_scalar,
    single_element,
    to_numpy,
)
from ..backend import zero_grad_where as _zero_grad_where_invalid
from . import _batched
from ._fov import FovExtent, compute_fov
from ._precision import narrow_half, resolved_far, widen_half
from ._registry import camera_from_dict, list_camera_models, model_class, register_model

__all__ = [
    "CameraModel",
    "FovExtent",
    "register_model",
    "camera_from_dict",
    "model_class",
    "list_camera_models",
    "stack",
    "INVALID_PIXEL",
    "MAX_IMAGE_SIDE",
    "MAX_PARAM",
]

#: Value written into ``uv`` where ``valid`` is False (outside every image).
INVALID_PIXEL = -1.0

def stack(cameras: Sequence[CameraModel]) -> CameraModel:
    """One batched camera from cameras of one model, image size and batch shape.

    The result has batch shape ``(len(cameras), *batch_shape)``; its parameters are
    Torch tensors when any input's are (promoted to one dtype), else NumPy arrays.
    See ``docs/geometry/batched.md``.
    """
    return _batched.stack(cameras)


#: Largest image width or height (pixels) of a camera: 2**20 = 1,048,576.
MAX_IMAGE_SIDE = 1 << 20
#: Largest magnitude of any camera parameter (focal lengths, principal point, distortion).
MAX_PARAM = 1e12
#: Smallest focal length (pixels).
MIN_FOCAL = 1e-6
#: Every camera must be valid and radially increasing for rays up to this incidence
#: (radians, 0.057 degrees) -- "monotonic near the centre".
CENTRE_CONE = 1e-3


def _check_size(name: str, value: Any) -> int:
    value = single_element(value, name, "one integer")
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if isinstance(value, (float, np.floating)) and float(value).is_integer():
            value = int(value)
        else:
            raise TypeError(f"{name} must be an integer number of pixels, got {value!r}")
    if value <= 0:
        raise ValueError(f"{name} must be positive, got {value}")
    if value > MAX_IMAGE_SIDE:
        raise ValueError(f"{name} = {value} exceeds the largest supported image side {MAX_IMAGE_SIDE}")
    return int(value)


def _check_param(name: str, raw: Any) -> float:
    """One camera parameter as a float: finite, at most ``MAX_PARAM`` in magnitude."""
    v = real_scalar(raw, f"parameter {name}")
    if abs(v) > MAX_PARAM:
        raise ValueError(f"parameter {name} = {v:g} is outside the supported range [-{MAX_PARAM:g}, {MAX_PARAM:g}]")
    if name in ("fx", "fy") and v < MIN_FOCAL:
        raise ValueError(f"parameter {name} must be >= {MIN_FOCAL:g} (pixels), got {v:g}")
    return v


#: Large batches are processed in pieces of this many elements on the CPU, so that
#: the temporaries of the element-wise model code stay in cache (2-3x faster for
#: 1M points with NumPy).  Results are identical to one call on the whole batch.
_CHUNK = 1 << 16


def _use_chunks(x: Any) -> bool:
    n = 1
    for d in tuple(x.shape)[:-1]:
        n *= int(d)
    if n <= 2 * _CHUNK:
        return False
    return (not is_torch(x)) or x.device.type == "cpu"


def _finite_rows(xp: Any, a: Any) -> Any:
    """``all(isfinite(a), axis=-1)`` one component at a time (NumPy's reduction over a
    short last axis is ~20x slower than the element-wise ``&``)."""
    ok = xp.isfinite(a[..., 0])
    for i in range(1, int(a.shape[-1])):
        ok = ok & xp.isfinite(a[..., i])
    return ok


def _pointwise(fn: Any, x: Any, name: str, in_dim: int, out_dim: int) -> Tuple[Any, Any]:
    """``fn(xp, x) -> (values, valid)`` on ``x`` checked as floats ``(..., in_dim)`` (``name``
    in errors); large CPU batches piecewise (:func:`_chunked`)."""
    x = as_float_array(x, name, last_dim=in_dim)
    xp = namespace(x)
    if _use_chunks(x):
        return _chunked(xp, fn, x, out_dim)
    return fn(xp, x)


def _chunked(xp: Any, fn: Any, x: Any, out_dim: int) -> Tuple[Any, Any]:
    """Apply ``fn(xp, flat_chunk) -> (values, valid)`` piecewise over the batch of ``x``."""
    batch = tuple(x.shape)[:-1]
    flat = xp.reshape(x, (-1, x.shape[-1]))
    n = flat.shape[0]
    parts = [fn(xp, flat[i : i + _CHUNK]) for i in range(0, n, _CHUNK)]
    values = xp.concat([p[0] for p in parts], axis=0)
    valid = xp.concat([p[1] for p in parts], axis=0)
    return xp.reshape(values, (*batch, out_dim)), xp.reshape(valid, batch)


#: largest binary exponent a scale factor may have, by item size (float16, 32, 64)
_MAX_EXP = {2: 14, 4: 126, 8: 1022}


def _unit_scale(xp: Any, points: Any) -> Any:
    """``(..., 1)`` powers of two taking each point's largest ``|component|`` into ``[0.5, 1)``.

    Exact (no rounding), constant for autograd; zero points get 1, and subnormal points
    the largest representable factor.
    """
    a = xp.abs(detach(points))
    m = xp.maximum(xp.maximum(a[..., 0:1], a[..., 1:2]), a[..., 2:3])  # (NumPy's max(axis=-1) is 10x slower)
    _, e = xp.frexp(m)
    lim = _MAX_EXP[m.element_size() if is_torch(m) else m.dtype.itemsize]
    return xp.ldexp(xp.ones_like(m), xp.clip(-e, -lim, lim))


class CameraModel:
    """Base class of every camera model.

    Subclasses set ``model`` (registry name), ``param_names`` (keyword order),
    ``defaults`` (parameters that may be omitted, normally distortion terms) and
    implement ``_project_normalized`` / ``_unproject_normalized``, which work on
    the normalised image plane ``m = ((u - cx) / fx, (v - cy) / fy)``.

    Cameras are immutable: :meth:`scaled` / :meth:`cropped` / :meth:`replace` return
    new cameras.  Parameters are plain floats -- or, for a *batched* (or tensor)
    camera, NumPy arrays / Torch tensors of one batch shape (scalars broadcast;
    ``requires_grad`` kept, so gradients reach them): see :attr:`batch_shape`,
    :func:`stack`, ``cam[i]``, :meth:`to` and ``docs/geometry/batched.md``.
    Scalar cameras are hashable; batched ones are not (``TypeError``).
    """

    model: ClassVar[str] = ""
    param_names: ClassVar[Tuple[str, ...]] = ()
    defaults: ClassVar[Dict[str, float]] = {}
    #: A bound on ``|mx|`` and ``|my|`` of every pixel the model can unproject validly
    #: (``inf``: none).  Models with a bounded image set it in ``_setup``; pixels beyond
    #: twice it are invalid without entering the model's arithmetic, where pixels far
    #: outside any image (up to 1e308) would overflow.
    _image_reach: ClassVar[float] = math.inf

    __slots__ = ("_width", "_height", "_params", "_fov_memo", "_batch", "__weakref__")

    def __init__(self, width: int, height: int, **params: Any) -> None:
        object.__setattr__(self, "_width", _check_size("width", width))
        object.__setattr__(self, "_height", _check_size("height", height))
        unknown = sorted(set(params) - set(self.param_names))
        if unknown:
            raise TypeError(
                f"{type(self).__name__} got unknown parameter(s) {unknown}; "
                f"its parameters are {list(self.param_names)}"
            )
        raws: Dict[str, Any] = {}
        for name in self.param_names:
            if name in params:
                raws[name] = params[name]
            elif name in self.defaults:
                raws[name] = self.defaults[name]
            else:
                raise TypeError(f"{type(self).__name__} missing required parameter {name!r}")
        if any(_batched.is_batch_value(v) for v in raws.values()):
            self._init_batched(raws)
            return
        object.__setattr__(self, "_batch", None)
        object.__setattr__(self, "_params", {name: _check_param(name, raw) for name, raw in raws.items()})
        self._validate_params()
        self._setup()
        self._check_centre()

    def _init_batched(self, raws: Dict[str, Any]) -> None:
        params, shape = _batched.prepare_params(type(self), raws)
        batch = _batched.build_elements(type(self), self._width, self._height, params, shape)
        object.__setattr__(self, "_params", params)
        object.__setattr__(self, "_batch", batch)
        for key, value in batch.derived.items():  # domain constants per element (theta_max, ...)
            object.__setattr__(self, key, value)

    # ------------------------------------------------------------------ hooks
    def _bind_constants(self) -> None:
        """On the private *bound* copy of a batched camera (parameters and domain constants
        are arrays there): replace shortcuts taken for particular parameter values (zero
        distortion terms) by the general formulas, so every parameter gets its gradient
        (subclass hook; see ``cameras/_batched.py``)."""

    def _validate_params(self) -> None:
        """Raise ValueError naming a parameter outside its range (subclass hook)."""

    def _setup(self) -> None:
        """Precompute derived constants (subclass hook); use ``_set`` to store."""

    def _check_centre(self) -> None:
        """Refuse parameters whose model is not valid and monotonic near the optical axis.

        Rays up to :data:`CENTRE_CONE` from +z in four azimuths must project validly,
        finitely and ever farther from the principal point; otherwise the distortion
        folds (or leaves the domain) next to the centre and no image can be formed.
        """
        if len(self.param_names) <= 4:  # fx, fy, cx, cy alone: nothing can fold
            return
        t = np.array([0.25, 0.5, 1.0]) * CENTRE_CONE
        st, ct = np.sin(t), np.cos(t)
        pts = [np.zeros(3) + [0.0, 0.0, 1.0]]
        for cx, cy in ((1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)):
            pts += list(np.stack([cx * st, cy * st, ct], axis=-1))
        arr = np.array(pts)
        uv, ok = self._project_flat(namespace(arr), arr)
        p = self._params
        m = np.hypot((uv[:, 0] - p["cx"]) / p["fx"], (uv[:, 1] - p["cy"]) / p["fy"])
        rings = m[1:].reshape(4, 3)
        if bool(ok.all()) and bool(np.all(np.diff(rings, axis=1) > 0)) and bool(np.all(rings[:, 0] > m[0])):
            return
        named = [f"{k}={v:g}" for k, v in p.items() if k not in ("fx", "fy", "cx", "cy") and v != 0.0]
        raise ValueError(
            f"{type(self).__name__}: parameters {', '.join(named) or 'fx, fy'} give a projection that is not "
            f"valid and increasing within {CENTRE_CONE:g} rad of the optical axis (the model folds at the centre)"
        )

    def _set(self, name: str, value: Any) -> None:
        object.__setattr__(self, name, value)

    def _project_normalized(self, xp: Any, points: Any) -> Tuple[Any, Any, Any]:
        """points (..., 3) -> (mx, my, valid) on the normalised plane."""
        raise NotImplementedError

    def _unproject_normalized(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any]:
        """normalised plane -> (unit rays (..., 3), valid)."""
        raise NotImplementedError

    # ---------------------------------------------------------- immutability
    def __setattr__(self, key: str, value: Any) -> None:
        raise AttributeError(f"{type(self).__name__} is immutable; use replace() or scaled()")

    def __getattr__(self, key: str) -> Any:
        params = object.__getattribute__(self, "_params")
        if key in params:
            return params[key]
        raise AttributeError(f"{type(self).__name__} has no attribute {key!r}")

    def __reduce__(self) -> Any:
        if self._batch is not None and self._batch.torch:  # (detached: a pickle holds no graph)
            params = {k: v.detach() for k, v in self._params.items()}
            return (_rebuild, (self.model, self._width, self._height, params))
        return (camera_from_dict, (self.to_dict(),))

    # ------------------------------------------------------------- batches
    @property
    def batch_shape(self) -> Tuple[int, ...]:
        """Shape of the camera batch: ``()`` for a scalar camera (and a 0-d tensor one)."""
        return () if self._batch is None else self._batch.shape

    def __bool__(self) -> bool:  # (a camera is always true; without this, truth testing would call len())
        return True

    def __len__(self) -> int:
        if not self.batch_shape:
            raise TypeError(f"len() of an unbatched {type(self).__name__} (batch shape ())")
        return self.batch_shape[0]

    def __getitem__(self, idx: Any) -> CameraModel:
        """The ``idx``-th camera of a batch (a float camera for NumPy parameters and an integer
        index; Torch parameters stay tensors, 0-d for an integer index) or a sub-batch."""
        if self._batch is None:
            raise TypeError(f"an unbatched {type(self).__name__} cannot be indexed")
        return _batched.index(self, idx)

    def to(self, device: Any = None, dtype: Any = None) -> CameraModel:
        """The camera with Torch tensor parameters on ``device`` and of ``dtype``
        (floats become float64 tensors unless ``dtype`` says otherwise; differentiable)."""
        return _batched.to(self, device, dtype)

    def detach(self) -> CameraModel:
        """The camera with its tensor parameters detached from autograd (itself if it has none)."""
        if self._batch is None or not self._batch.torch:
            return self
        return self.replace(**{k: v.detach() for k, v in self._params.items()})

    # ------------------------------------------------------------ properties
    @property
    def width(self) -> int:
        return self._width

    @property
    def height(self) -> int:
        return self._height

    @property
    def size(self) -> Tuple[int, int]:
        """``(width, height)``."""
        return (self._width, self._height)

    @property
    def params(self) -> Dict[str, Any]:
        """A copy of the parameters, in ``param_names`` order (arrays / tensors when batched)."""
        return dict(self._params)

    @property
    def K(self) -> Any:
        """3x3 intrinsic matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (``(*batch_shape, 3, 3)``
        in the parameters' framework when batched)."""
        p = self._params
        if self._batch is not None:
            return _batched.stacked_K(self)
        return np.array([[p["fx"], 0.0, p["cx"]], [0.0, p["fy"], p["cy"]], [0.0, 0.0, 1.0]])

    def __repr__(self) -> str:
        if self._batch is not None:
            shown = ", ".join(f"{k}={np.array2string(to_numpy(v), precision=6)}" for k, v in self._params.items())
            return (f"{type(self).__name__}(width={self._width}, height={self._height}, "
                    f"batch_shape={self.batch_shape}, {shown})")
        shown = ", ".join(
            f"{k}={v:.10g}" for k, v in self._params.items()
            if k not in self.defaults or v != self.defaults[k]
        )
        return f"{type(self).__name__}(width={self._width}, height={self._height}, {shown})"

    def __eq__(self, other: object) -> bool:
        if self._batch is not None or getattr(other, "_batch", None) is not None:
            return _batched.equal(self, other)
        return (
            type(other) is type(self)
            and self.size == other.size  # type: ignore[attr-defined]
            and self._params == other._params  # type: ignore[attr-defined]
        )

    def __hash__(self) -> int:
        if self._batch is not None:
            raise TypeError(
                f"a {type(self).__name__} with array or tensor parameters (batch shape {self.batch_shape}) is not "
                "hashable; use a scalar camera (float parameters) or to_dict() as a key"
            )
        return hash((type(self).__name__, self.size, tuple(self._params.items())))

    # ------------------------------------------------------------- core ops
    def project(self, points: Any) -> Tuple[Any, Any]:
        """Project 3-D points ``(..., 3)`` in the camera frame to pixels.

        Returns ``(uv, valid)`` with ``uv`` of shape ``(..., 2)`` in the input's
        framework, dtype and device, and a boolean ``valid`` of shape ``(...)``.
        The scale of the points does not matter (central camera).  Half precision (float16,
        bfloat16) is computed in float32; pixels beyond its range are invalid.
        """
        points, half = widen_half(points)
        if self._batch is not None:
            return narrow_half(*_batched.project(self, points, _CHUNK), half, INVALID_PIXEL)
        return narrow_half(*_pointwise(self._project_flat, points, "points", 3, 2), half, INVALID_PIXEL)

    def _project_flat(self, xp: Any, points: Any) -> Tuple[Any, Any]:
        finite = _finite_rows(xp, points)
        safe = xp.where(finite[..., None], points, xp.ones_like(points))
        # central camera: scale each point by an exact power of two so that its largest
        # component lies in [0.5, 1); the model math then neither overflows nor underflows
        # for points anywhere in [1e-300, 1e300] (and the gradient is the true one)
        safe = safe * _unit_scale(xp, safe)
        mx, my, valid = self._project_normalized(xp, safe)
        p = self._params
        with np.errstate(over="ignore"):  # |m| beyond ~1e308 / f: inf pixels, invalid just below
            u = mx * p["fx"] + p["cx"]
            v = my * p["fy"] + p["cy"]
        valid = valid & finite & xp.isfinite(u) & xp.isfinite(v)
        _zero_grad_where_invalid(safe, valid[..., None])
        uv = xp.stack([u, v], axis=-1)
        uv = xp.where(valid[..., None], uv, xp.full_like(uv, INVALID_PIXEL))
        return uv, valid

    def unproject(self, uv: Any) -> Tuple[Any, Any]:
        """Unit rays ``(..., 3)`` for pixels ``(..., 2)``; returns ``(rays, valid)``.

        A batched camera of batch shape ``S`` takes ``points`` / ``uv`` of shape
        ``(*S, ..., k)`` (one set per camera; leading dimensions of size 1 broadcast) or
        with at most ``len(S)`` dimensions before ``k`` (shared by every camera, e.g.
        ``(N, k)`` -> results ``(*S, N, .)``); see ``docs/geometry/batched.md``.  Half precision is
        computed in float32; rays of pixels far outside any image that do not project back onto
        them are invalid (``camgeo/cameras/_precision.py``).
        """
        uv, half = widen_half(uv)
        if self._batch is not None:
            return narrow_half(*_batched.unproject(self, uv), half, None)
        return narrow_half(*_pointwise(self._unproject_flat, uv, "uv", 2, 3), half, None)

    def _unproject_flat(self, xp: Any, uv: Any) -> Tuple[Any, Any]:
        finite = _finite_rows(xp, uv)
        p = self._params
        u, v = uv[..., 0], uv[..., 1]
        if not all_true(xp, finite):  # keep non-finite pixels out of the model's arithmetic
            u, v = xp.where(finite, u, xp.zeros_like(u)), xp.where(finite, v, xp.zeros_like(v))
        mx = (u - p["cx"]) / p["fx"]
        my = (v - p["cy"]) / p["fy"]
        m, far = xp.maximum(xp.abs(detach(mx)), xp.abs(detach(my))), None
        if self._image_reach < math.inf:  # (a float on a scalar camera, which batched ones unproject with)
            far = m > 2.0 * self._image_reach
            if bool(xp.any(far)):
                mx, my = xp.where(far, xp.zeros_like(mx), mx), xp.where(far, xp.zeros_like(my), my)
            else:
                far = None
        rays, valid = self._unproject_normalized(xp, mx, my)
        if far is not None:
            valid = valid & ~far
        # a ray that underflowed or overflowed to (near) zero length is never valid (NaN / inf
        # rays fail both comparisons, so this is also the finiteness test; a huge component of an
        # invalid ray overflows n2 to inf, which fails it too)
        with np.errstate(over="ignore"):
            n2 = rays[..., 0] * rays[..., 0] + rays[..., 1] * rays[..., 1] + rays[..., 2] * rays[..., 2]
        valid = resolved_far(self, xp, u, v, m, rays, valid & finite & (n2 > 0.25) & (n2 < 4.0))
        _zero_grad_where_invalid(mx, valid)
        _zero_grad_where_invalid(my, valid)
        if not all_true(xp, valid):  # (the where over (..., 3) costs more than the test)
            rays = xp.where(valid[..., None], rays, xp.zeros_like(rays))
        return rays, valid

    # ------------------------------------------------------------ utilities
    def contains(self, uv: Any, margin: float = 0.0) -> Any:
        """Whether pixels lie inside the image rectangle ``[-0.5, W-0.5] x [-0.5, H-0.5]``.

        ``margin`` (pixels) shrinks the rectangle on every side.
        """
        uv = as_float_array(uv, "uv", last_dim=2)
        lo = -0.5 + margin
        return (
            (uv[..., 0] >= lo)
            & (uv[..., 0] <= self._width - 0.5 - margin)
            & (uv[..., 1] >= lo)
            & (uv[..., 1] <= self._height - 0.5 - margin)
        )

    def pixel_grid(self, like: Any = None) -> Any:
        """Pixel-centre coordinates ``(H, W, 2)`` (float64 NumPy, or like ``like``)."""
        u = np.arange(self._width, dtype=np.float64)
        v = np.arange(self._height, dtype=np.float64)
        uu, vv = np.meshgrid(u, v)
        grid = np.stack([uu, vv], axis=-1)
        if like is not None and is_torch(like):
            import torch

            return torch.as_tensor(grid, dtype=like.dtype, device=like.device)
        if like is not None:
            return grid.astype(np.asarray(like).dtype, copy=False)
        return grid

    def rays(self, like: Any = None) -> Tuple[Any, Any]:
        """Unit rays of every pixel centre: ``(rays (H, W, 3), valid (H, W))`` (``(*S, H, W, .)`` batched)."""
        grid = self.pixel_grid(like)
        if self.batch_shape:
            grid = grid.reshape((1,) * len(self.batch_shape) + tuple(grid.shape))
        return self.unproject(grid)

    def to_dict(self) -> Dict[str, Any]:
        """``{"model", "width", "height", "params"}``; see :func:`camera_from_dict`."""
        params: Dict[str, Any] = dict(self._params)
        if self._batch is not None:  # JSON-ready lists (detached; camera_from_dict reads them back)
            params = {k: to_numpy(v).tolist() for k, v in params.items()}
        return {
            "model": self.model,
            "width": self._width,
            "height": self._height,
            "params": params,
        }

    def replace(self, **changes: Any) -> CameraModel:
        """A new camera with some parameters (or ``width`` / ``height``) changed."""
        kw: Dict[str, Any] = dict(self._params)
        kw["width"] = self._width
        kw["height"] = self._height
        for k, v in changes.items():
            if k not in kw:
                raise TypeError(f"{type(self).__name__} has no parameter {k!r}")
            kw[k] = v
        return type(self)(**kw)

    def scaled(self, s: float, sy: float | None = None) -> CameraModel:
        """The camera of the image resized by ``s`` (``sy`` for a different vertical factor).

        The new size is ``round(W * s) x round(H * sy)``; focal lengths scale by the
        factor and the principal point keeps the pixel-centre convention:
        ``c' = (c + 0.5) * s - 0.5``.  Distortion terms are unchanged.
        """
        sx = float(s)
        sy = sx if sy is None else float(sy)
        if not (math.isfinite(sx) and sx > 0 and math.isfinite(sy) and sy > 0):
            raise ValueError(f"scale factors must be finite and > 0, got s={s}, sy={sy}")
        p = self._params
        return self.replace(
            width=max(1, int(round(self._width * sx))),
            height=max(1, int(round(self._height * sy))),
            fx=p["fx"] * sx,
            fy=p["fy"] * sy,
            cx=(p["cx"] + 0.5) * sx - 0.5,
            cy=(p["cy"] + 0.5) * sy - 0.5,
        )

    def cropped(self, left: int, top: int, width: int, height: int) -> CameraModel:
        """The camera of the sub-image ``[top:top+height, left:left+width]``.

        ``left`` / ``top`` may be negative or exceed the image (padding).
        """
        p = self._params
        return self.replace(
            width=width, height=height, cx=p["cx"] - float(left), cy=p["cy"] - float(top)
        )

    def fov(self, samples: int = 2001) -> FovExtent:
        """Field of view of the image (radians); see :class:`FovExtent`.

        Computed once per camera and ``samples`` (cameras are immutable) and kept on the camera.
        """
        memo: Dict[int, FovExtent]
        try:
            memo = object.__getattribute__(self, "_fov_memo")
        except AttributeError:
            memo = {}
            object.__setattr__(self, "_fov_memo", memo)
        fov = memo.get(samples)
        if fov is None:
            if self._batch is not None:  # per element, as arrays of the batch shape
                parts = [e.fov(samples) for e in self._batch.elements]
                h, v, m = (np.array(a).reshape(self.batch_shape) for a in zip(*parts))
                fov = FovExtent(h, v, m)  # type: ignore[arg-type]
            else:
                fov = compute_fov(self, samples)
            memo[samples] = fov
        return fov


def _rebuild(model: str, width: int, height: int, params: Dict[str, Any]) -> CameraModel:
    """Unpickle a camera with tensor parameters."""
    return model_class(model)(width=width, height=height, **params)


#: A camera or one per image: what the batch-aware functions take (``warp``, the ERP conversions;
#: ``docs/geometry/batched.md``).  At run time the sequence is a list or a tuple.
Cameras = Union[CameraModel, Sequence[CameraModel]]
