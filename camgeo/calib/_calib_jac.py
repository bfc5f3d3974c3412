"""Projections of camera-frame points and their Jacobians, for the calibration solver.

``project_jacobian(cls, size, params, free, points, method)`` returns the pixels ``(N, 2)``, their
validity ``(N,)``, ``d uv / d params[free]`` ``(N, 2, F)`` and ``d uv / d point`` ``(N, 2, 3)``:

* ``"autograd"`` (Torch): the camera is built with ``(N,)`` copies of each parameter, one per point,
  and the points require gradients, so two backward passes (``u``, then ``v``) give every row of
  both Jacobians whatever the number of parameters (the trick of ``fitting._torch_residuals``);
* ``"numeric"`` (NumPy only): central differences -- two cameras per free parameter (one-sided at
  the edge of the parameter's domain) and six projections for the point derivatives (a step
  relative to each point's norm: the models are central, so only the direction matters).

Both give the same numbers to ~1e-7 relative; ``"auto"`` picks autograd when Torch is already imported
(see :func:`resolve_method`).
"""

from __future__ import annotations

import importlib.util
import sys
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

Jac = Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]

METHODS = ("auto", "autograd", "numeric")


def resolve_method(method: str) -> str:
    """``"autograd"`` or ``"numeric"`` for the ``jacobian=`` argument.

    ``"auto"`` is autograd when Torch is already imported, else numeric: importing Torch takes seconds
    (2-4 s measured on the project's 2-core machine), more than the numeric Jacobians cost a whole
    calibration (0.8 s for Kannala-Brandt, 20 views x 65 corners, against 0.4 s with autograd)."""
    if method not in METHODS:
        raise ValueError(f"jacobian must be one of {', '.join(METHODS)}, got {method!r}")
    if method == "auto":
        return "autograd" if "torch" in sys.modules else "numeric"
    if method == "autograd" and importlib.util.find_spec("torch") is None:
        from .._extras import install_hint

        raise ModuleNotFoundError(f"jacobian='autograd' needs torch: {install_hint('torch')}", name="torch")
    return method


def make_camera(cls: Any, size: Tuple[int, int], params: Dict[str, float]) -> Optional[Any]:
    """The camera, or ``None`` when ``params`` are outside the model's domain."""
    try:
        return cls(width=size[0], height=size[1], **params)
    except (ValueError, TypeError):
        return None


def project(cls: Any, size: Tuple[int, int], params: Dict[str, float],
            points: np.ndarray) -> Optional[Tuple[np.ndarray, np.ndarray]]:
    """``(uv, valid)`` of camera-frame points; ``None`` when the parameters are outside the domain."""
    cam = make_camera(cls, size, params)
    if cam is None:
        return None
    uv, ok = cam.project(points)
    return np.asarray(uv), np.asarray(ok)


def _per_point_copy(cam: Any, leaves: Dict[str, Any]) -> Any:
    """``cam`` with its parameters replaced by ``(N,)`` tensors (one entry per point) and its domain
    constants kept: what ``cameras/_batched.bind`` builds for a batch, without constructing ``N``
    float cameras (the float camera ``cam`` has validated the values and computed the constants)."""
    b = object.__new__(type(cam))
    object.__setattr__(b, "_width", cam.width)
    object.__setattr__(b, "_height", cam.height)
    object.__setattr__(b, "_batch", None)
    object.__setattr__(b, "_params", leaves)
    for key, value in vars(cam).items():
        object.__setattr__(b, key, value)
    b._bind_constants()  # the general formulas: shortcuts for zero terms would cut their gradients
    return b


def _autograd(cls: Any, size: Tuple[int, int], params: Dict[str, float], free: Sequence[str],
              points: np.ndarray) -> Optional[Jac]:
    import torch

    cam = make_camera(cls, size, params)
    if cam is None:
        return None
    n = len(points)
    leaves = {k: torch.full((n,), float(v), dtype=torch.float64, requires_grad=k in free)
              for k, v in params.items()}
    pts = torch.from_numpy(np.ascontiguousarray(points, dtype=np.float64)).clone().requires_grad_(True)
    uv, ok = _per_point_copy(cam, leaves).project(pts)
    wrt = [leaves[k] for k in free] + [pts]
    rows_p, rows_x = [], []
    for c in range(2):
        g = torch.autograd.grad(uv[:, c].sum(), wrt, retain_graph=c == 0, allow_unused=True)
        rows_p.append(np.stack([np.zeros(n) if gi is None else gi.numpy() for gi in g[:-1]], axis=1)
                      if free else np.zeros((n, 0)))
        rows_x.append(np.zeros((n, 3)) if g[-1] is None else g[-1].numpy())
    Jp, Jx = np.stack(rows_p, axis=1), np.stack(rows_x, axis=1)
    okn = ok.numpy()
    Jp[~okn], Jx[~okn] = 0.0, 0.0
    return uv.detach().numpy(), okn, Jp, Jx


def _param_step(value: float) -> float:
    return 1e-6 * max(abs(value), 1e-2)


def _numeric(cls: Any, size: Tuple[int, int], params: Dict[str, float], free: Sequence[str],
             points: np.ndarray) -> Optional[Jac]:
    base = project(cls, size, params, points)
    if base is None:
        return None
    uv, ok = base
    n = len(points)
    Jp = np.zeros((n, 2, len(free)))
    for j, name in enumerate(free):
        h = _param_step(params[name])
        plus = project(cls, size, {**params, name: params[name] + h}, points)
        minus = project(cls, size, {**params, name: params[name] - h}, points)
        if plus is not None and minus is not None:
            Jp[:, :, j] = (plus[0] - minus[0]) / (2 * h)
        elif plus is not None:
            Jp[:, :, j] = (plus[0] - uv) / h
        elif minus is not None:
            Jp[:, :, j] = (uv - minus[0]) / h
    cam = make_camera(cls, size, params)
    assert cam is not None
    hx = 1e-6 * np.linalg.norm(points, axis=-1)
    Jx = np.zeros((n, 2, 3))
    for a in range(3):
        step = np.zeros_like(points)
        step[:, a] = hx
        up, um = np.asarray(cam.project(points + step)[0]), np.asarray(cam.project(points - step)[0])
        Jx[:, :, a] = (up - um) / (2 * hx[:, None])
    Jp[~ok], Jx[~ok] = 0.0, 0.0
    return uv, ok, Jp, Jx


def project_jacobian(cls: Any, size: Tuple[int, int], params: Dict[str, float], free: Sequence[str],
                     points: np.ndarray, method: str) -> Optional[Jac]:
    """``(uv, valid, d uv / d free params, d uv / d point)``; ``None`` outside the model's domain."""
    if method == "autograd":
        return _autograd(cls, size, params, free, points)
    return _numeric(cls, size, params, free, points)
