"""Unified-projection family: Mei (OpenCV ``cv2.omnidir``), UCM, EUCM and Double Sphere.

All four models first put the point on a sphere (or, for EUCM, an ellipsoid)
centred on the camera and then project it perspectively from a centre shifted
back along the optical axis.  That is why they can see rays past 90 degrees and,
for suitable parameters, past 180 degrees of field of view.

Notation (every formula below): ``(x, y, z)`` the point in the OpenCV camera
frame, ``d = |(x, y, z)|``, and ``m = ((u - cx) / fx, (v - cy) / fy)`` the
normalised image coordinates with ``r^2 = mx^2 + my^2``.  ``w(alpha)`` is
``alpha / (1 - alpha)`` for ``alpha <= 1/2`` and ``(1 - alpha) / alpha`` above.

Validity follows the papers: projection is valid on ``Omega`` (the part of
space where the model is injective) and unprojection on ``Theta`` (the image of
``Omega``); both are stated in each class docstring.  The one deviation is the
Double Sphere ``Omega``, where the paper's ``w2`` is not the exact boundary (see
:class:`DoubleSphere`).  The UCM ``Theta`` is the one the paper states; Basalt's
code checks ``r^2 < 1/(2 alpha - 1)`` on the ``(1 - alpha)``-scaled coordinates,
which is looser than its own documented set.  Unprojection returns
unit rays.  Every inverse is closed form except Mei with radial-tangential
distortion, which first removes the distortion with a damped 2-D Newton solve.
"""

from __future__ import annotations

import math
from typing import Any, Tuple

import numpy as np

from ..backend import detach
from ._common import far_pixels_overflow, odd_poly, odd_poly_inverse, odd_poly_value
from ._solvers import safe_div, safe_div_inf, safe_sqrt, solve_2d, solve_monotonic
from .base import CameraModel, register_model

__all__ = ["Mei", "UnifiedCamera", "ExtendedUnified", "DoubleSphere"]


def _w(alpha: float) -> float:
    """``alpha / (1 - alpha)`` for ``alpha <= 1/2``, else ``(1 - alpha) / alpha``."""
    return alpha / (1.0 - alpha) if alpha <= 0.5 else (1.0 - alpha) / alpha


def _ellipsoid_reach(alpha: float, beta: float) -> float:
    """Largest ``r`` of ``Theta`` (``r^2 <= 1 / (beta (2 alpha - 1))``); ``inf`` for ``alpha <= 1/2``."""
    # (as 1 / (sqrt(beta) sqrt(2 alpha - 1)): the product beta (2 alpha - 1) underflows for a subnormal beta)
    return 1.0 / (math.sqrt(beta) * math.sqrt(2.0 * alpha - 1.0)) if alpha > 0.5 else math.inf


def _check_unit_interval(name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"parameter {name} must lie in [0, 1], got {value}")


#: the largest ``r^2`` of Mei's undistorted plane evaluated when the radial factor folds farther out (a tiny
#: negative ``k2`` folds at r ~ |k2|^(-1/4), up to 1e77, where its polynomial overflows): points beyond
#: r = 1e15 -- within ~1e-15 rad of the domain's edge -- are invalid there, as in OpenCV's model
_R2_CAP = 1e30


def _radtan_injective_r2(k1: float, k2: float) -> float:
    """Smallest ``s = r^2 > 0`` where ``d/dr [r (1 + k1 r^2 + k2 r^4)]`` vanishes.

    ``1 + 3 k1 s + 5 k2 s^2 = 0``; ``inf`` when it has no positive root (the
    radial polynomial then increases for every radius).
    """
    roots = []
    if k2 == 0.0:
        if k1 < 0.0:
            roots.append(-1.0 / (3.0 * k1))
    else:
        disc = 9.0 * k1 * k1 - 20.0 * k2
        if disc >= 0.0:
            sq = math.sqrt(disc)
            # numerically stable pair of roots of 5 k2 s^2 + 3 k1 s + 1
            q = -0.5 * (3.0 * k1 + math.copysign(sq, k1 if k1 != 0.0 else 1.0))
            cands = [q / (5.0 * k2)] + ([1.0 / q] if q != 0.0 else [])
            roots.extend(c for c in cands if c > 0.0)
    return min(roots) if roots else math.inf


def _ellipsoid_unproject(xp: Any, mx: Any, my: Any, alpha: float, beta: float) -> Tuple[Any, Any]:
    """Closed-form EUCM inverse (UCM is ``beta = 1``): unit rays and ``Theta``.

    ``mz = (1 - beta alpha^2 r^2) / (alpha sqrt(1 - (2 alpha - 1) beta r^2) + 1 - alpha)``
    and the ray is ``(mx, my, mz)`` normalised.
    """
    if alpha <= 0.5:  # Theta is the whole plane: far pixels arrive (those beyond ~1e150 overflow, invalid)
        with far_pixels_overflow(xp, mx, my):
            return _ellipsoid_rays(xp, mx, my, alpha, beta)
    return _ellipsoid_rays(xp, mx, my, alpha, beta)  # (far pixels set aside by the base class)


def _ellipsoid_rays(xp: Any, mx: Any, my: Any, alpha: float, beta: float) -> Tuple[Any, Any]:
    r2 = mx * mx + my * my
    disc = 1.0 - (2.0 * alpha - 1.0) * beta * r2
    valid = disc >= 0 if alpha > 0.5 else xp.ones_like(r2, dtype=xp.bool)
    mz = safe_div(xp, 1.0 - beta * alpha * alpha * r2, alpha * safe_sqrt(xp, disc) + (1.0 - alpha))
    n = safe_sqrt(xp, r2 + mz * mz)
    rays = xp.stack([safe_div(xp, mx, n), safe_div(xp, my, n), safe_div(xp, mz, n)], axis=-1)
    return rays, valid & (n > 0)


# --------------------------------------------------------------------------- Mei
@register_model
class Mei(CameraModel):
    """Mei unified omnidirectional camera with radial-tangential distortion.

    Identical to OpenCV's ``cv2.omnidir`` (skew 0) and Kalibr ``omni-radtan``::

        (xs, ys, zs) = (x, y, z) / d                      (unit sphere)
        (xu, yu) = (xs, ys) / (zs + xi)                   (shifted perspective)
        r^2 = xu^2 + yu^2,  g = 1 + k1 r^2 + k2 r^4
        xd = xu g + 2 p1 xu yu + p2 (r^2 + 2 xu^2)
        yd = yu g + p1 (r^2 + 2 yu^2) + 2 p2 xu yu
        (u, v) = (fx xd + cx, fy yd + cy)

    ``xi >= 0``.  With ``xi = 0`` it is a pinhole with OpenCV's 4-term
    distortion; ``xi = 1`` is the stereographic (parabolic-mirror) case.

    Valid projection ``Omega``: ``zs > -min(xi, 1/xi)`` -- the part of the sphere
    on which projecting from ``(0, 0, -xi)`` is one-to-one (for ``xi > 1`` the
    centre lies outside the sphere and the limit is where its view rays are
    tangent) -- and ``r^2 < r_max^2``, the monotonic part of the radial factor
    ``r (1 + k1 r^2 + k2 r^4)`` (``r_max`` is :attr:`r_max`, possibly ``inf``; a fold beyond
    ``r = 1e15`` is taken at 1e15).

    Valid unprojection ``Theta``: the Newton solve of the distortion converged to
    an undistorted point with ``r^2 < r_max^2``, and the lift to the sphere exists:
    ``1 + (1 - xi^2) r^2 >= 0``.  The lift is
    ``zs + xi = (xi + sqrt(1 + (1 - xi^2) r^2)) / (1 + r^2)``,
    ``(xs, ys) = (zs + xi) (xu, yu)``.  Without distortion the whole inverse is
    closed form.

    Example:
        >>> import numpy as np, camgeo
        >>> cam = camgeo.Mei(width=800, height=800, fx=300, fy=300, cx=399.5, cy=399.5, xi=1.5)
        >>> ray = np.array([0.0, 1.0, -0.5])            # 117 degrees off-axis
        >>> uv, ok = cam.project(ray)
        >>> back, ok2 = cam.unproject(uv)
        >>> bool(ok and ok2), np.allclose(back, ray / np.linalg.norm(ray))
        (True, True)
    """

    model = "mei"
    param_names = ("fx", "fy", "cx", "cy", "xi", "k1", "k2", "p1", "p2")
    defaults = {"k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0}

    def _validate_params(self) -> None:
        if self._params["xi"] < 0:
            raise ValueError(f"parameter xi must be >= 0, got {self._params['xi']}")

    def _setup(self) -> None:
        p = self._params
        xi = p["xi"]
        self._set("_w_sphere", xi if xi <= 1.0 else 1.0 / xi)
        r2max = _radtan_injective_r2(p["k1"], p["k2"])
        if math.isfinite(r2max) and r2max > _R2_CAP:  # (a fold beyond r = 1e15, e.g. a tiny k2 < 0: see _R2_CAP)
            r2max = _R2_CAP
        self._set("_r2_max", r2max)
        distorted = any(p[k] != 0.0 for k in ("k1", "k2", "p1", "p2"))
        self._set("_distorted", distorted)
        # the image: undistorted points with r^2 < r_max^2 and, for xi > 1, r^2 <= 1 / (xi^2 - 1)
        # (the lift exists); distorted, no farther than the bound of _undistort
        upper2 = r2max if xi <= 1.0 else min(r2max, 1.0 / (xi * xi - 1.0))
        if not math.isfinite(upper2):
            reach = math.inf
        elif distorted:
            reach = float(odd_poly_value(math.sqrt(upper2), (p["k1"], p["k2"])))
            reach += 4.0 * (abs(p["p1"]) + abs(p["p2"])) * upper2
        else:
            reach = math.sqrt(upper2)
        self._set("_image_reach", reach)

    def _bind_constants(self) -> None:
        self._set("_distorted", True)

    @property
    def r_max(self) -> Any:
        """Largest undistorted radius ``|(xu, yu)|`` of the monotonic radial part (may be inf;
        an array of the batch shape for a batched camera)."""
        r2 = self._r2_max
        return math.sqrt(r2) if isinstance(r2, float) else np.sqrt(r2)

    def _distort(self, xu: Any, yu: Any) -> Tuple[Any, Any, Any, Any, Any, Any]:
        p = self._params
        k1, k2, p1, p2 = p["k1"], p["k2"], p["p1"], p["p2"]
        r2 = xu * xu + yu * yu
        g = 1.0 + r2 * (k1 + k2 * r2)
        dg = 2.0 * (k1 + 2.0 * k2 * r2)  # (d g / d r2) * 2
        xy = xu * yu
        xd = xu * g + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xu * xu)
        yd = yu * g + p1 * (r2 + 2.0 * yu * yu) + 2.0 * p2 * xy
        a = g + dg * xu * xu + 2.0 * p1 * yu + 6.0 * p2 * xu
        b = dg * xy + 2.0 * p1 * xu + 2.0 * p2 * yu
        d = g + dg * yu * yu + 6.0 * p1 * yu + 2.0 * p2 * xu
        return xd, yd, a, b, b, d

    def _project_normalized(self, xp: Any, points: Any) -> Tuple[Any, Any, Any]:
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        xi = self._params["xi"]
        dist = safe_sqrt(xp, x * x + y * y + z * z)
        den = z + xi * dist
        valid = z > -self._w_sphere * dist
        # a tiny xi (1e-300) puts points at 90 degrees at |xu| ~ 1 / xi: an overflow there gives
        # inf pixels, invalid (the base class's finiteness test)
        xu, yu = safe_div_inf(xp, x, den), safe_div_inf(xp, y, den)
        with np.errstate(over="ignore"):
            valid = valid & (xu * xu + yu * yu < self._r2_max)
        if not self._distorted:
            return xu, yu, valid
        # the distortion only where the point can be valid (no overflow, finite gradients)
        xu, yu = xp.where(valid, xu, xp.zeros_like(xu)), xp.where(valid, yu, xp.zeros_like(yu))
        with np.errstate(over="ignore", invalid="ignore"):  # r^4 k2 beyond 1e308: inf / NaN pixels, invalid
            xd, yd, a, b, c, d = self._distort(xu, yu)
            return xd, yd, valid & (a * d - b * c > 0)

    def _undistort(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any, Any]:
        """Undistorted ``(xu, yu, converged)``: 2-D Newton on the distortion map.

        When there is radial distortion the start point comes from solving the
        radial part alone on its monotonic branch, so that the 2-D iteration
        starts next to the right root even far from the centre.
        """
        p = self._params
        x0 = y0 = None
        xi = p["xi"]
        coeffs = (p["k1"], p["k2"])
        upper2 = self._r2_max if xi <= 1.0 else min(self._r2_max, 1.0 / (xi * xi - 1.0))
        hopeless = None
        if math.isfinite(upper2):
            # No undistorted point with r^2 <= upper2 maps further out than the radial
            # maximum plus the largest tangential term (|tangential| <= 4 (|p1|+|p2|) r^2):
            # such pixels are invalid, and are not iterated on.
            rmax = math.sqrt(upper2)
            reach = float(odd_poly_value(rmax, coeffs)) + 4.0 * (abs(p["p1"]) + abs(p["p2"])) * upper2
            hopeless = xp.hypot(mx, my) > reach * (1.0 + 1e-9)
            mx = xp.where(hopeless, xp.zeros_like(mx), mx)
            my = xp.where(hopeless, xp.zeros_like(my), my)
        if (coeffs[0] != 0.0 or coeffs[1] != 0.0) and math.prod(mx.shape) > 0:
            rho = xp.hypot(mx, my)
            if math.isfinite(upper2):
                rmax = math.sqrt(upper2)
            else:  # the radial factor increases without bound: bracket the largest target
                need = float(xp.max(detach(rho)))
                rmax = 1.0
                while float(odd_poly_value(rmax, coeffs)) < need and rmax < 1e300:
                    rmax *= 2.0
            target = xp.minimum(rho, xp.full_like(rho, float(odd_poly_value(rmax, coeffs))))
            if math.isfinite(upper2):  # a fixed range: the shared dense table
                r0, _ = odd_poly_inverse(coeffs, rmax)(xp, detach(target))
            else:
                r0, _ = solve_monotonic(xp, lambda t: odd_poly(t, coeffs), detach(target), rmax)
            scale = xp.where(rho > 0, safe_div(xp, r0, rho), xp.ones_like(rho))
            x0, y0 = scale * detach(mx), scale * detach(my)
        xu, yu, ok = solve_2d(xp, self._distort, mx, my, x0, y0)
        if hopeless is not None:
            ok = ok & ~hopeless
        return xu, yu, ok

    def _unproject_normalized(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any]:
        if math.isfinite(self._image_reach):  # far pixels were set aside by the base class
            return self._unproject_mei(xp, mx, my)
        # the whole plane is the image (xi <= 1, r_max = inf): pixels up to 1e308 reach
        # the Newton solve and the Jacobian test (those beyond ~1e150 overflow, invalid)
        with far_pixels_overflow(xp, mx, my):
            return self._unproject_mei(xp, mx, my)

    def _unproject_mei(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any]:
        xi = self._params["xi"]
        if self._distorted:
            xu, yu, ok = self._undistort(xp, mx, my)
            _, _, a, b, c, d = self._distort(xu, yu)
            ok = ok & (a * d - b * c > 0)
        else:
            xu, yu, ok = mx, my, xp.ones_like(mx, dtype=xp.bool)
        r2 = xu * xu + yu * yu
        disc = 1.0 + (1.0 - xi * xi) * r2
        valid = ok & (r2 < self._r2_max) & (disc >= 0)
        k = (xi + safe_sqrt(xp, disc)) / (1.0 + r2)
        rays = xp.stack([k * xu, k * yu, k - xi], axis=-1)
        return rays, valid


# --------------------------------------------------------------------------- UCM
@register_model
class UnifiedCamera(CameraModel):
    """Unified camera model (UCM) in the ``alpha`` form of Usenko et al. 2018 / Basalt ``ucm``::

        (u, v) = (fx x / (alpha d + (1 - alpha) z) + cx,  fy y / (...) + cy),   alpha in [0, 1]

    It equals :class:`Mei` without distortion with ``xi = alpha / (1 - alpha)``
    and focal lengths ``f / (1 - alpha)``; ``alpha = 0`` is a pinhole.

    Valid projection ``Omega = {z > -w(alpha) d}``.

    Valid unprojection ``Theta``: all of the plane for ``alpha <= 1/2``, else
    ``r^2 <= 1 / (2 alpha - 1)`` (the paper writes it on the scaled coordinates
    ``(1 - alpha) m``, where it reads ``r^2 <= (1 - alpha)^2 / (2 alpha - 1)``).
    Closed-form inverse: ``mz = (1 - alpha^2 r^2) / (alpha sqrt(1 - (2 alpha - 1) r^2)
    + 1 - alpha)``, ray = ``(mx, my, mz)`` normalised (this form stays finite at
    ``alpha = 1``).
    """

    model = "unified"
    param_names = ("fx", "fy", "cx", "cy", "alpha")

    def _validate_params(self) -> None:
        _check_unit_interval("alpha", self._params["alpha"])

    def _setup(self) -> None:
        self._set("_w", _w(self._params["alpha"]))
        self._set("_image_reach", _ellipsoid_reach(self._params["alpha"], 1.0))

    def _project_normalized(self, xp: Any, points: Any) -> Tuple[Any, Any, Any]:
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        a = self._params["alpha"]
        dist = safe_sqrt(xp, x * x + y * y + z * z)
        den = a * dist + (1.0 - a) * z
        valid = z > -self._w * dist
        # (a subnormal alpha leaves den subnormal at 90 degrees: inf pixels, invalid)
        return safe_div_inf(xp, x, den), safe_div_inf(xp, y, den), valid

    def _unproject_normalized(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any]:
        return _ellipsoid_unproject(xp, mx, my, self._params["alpha"], 1.0)


# -------------------------------------------------------------------------- EUCM
@register_model
class ExtendedUnified(CameraModel):
    """Extended unified camera model (EUCM, Khomutenko et al. 2016).

    As COLMAP ``EUCM``, Basalt ``eucm`` and Kalibr ``eucm``::

        rho = sqrt(beta (x^2 + y^2) + z^2)
        (u, v) = (fx x / (alpha rho + (1 - alpha) z) + cx,  fy y / (...) + cy)

    ``alpha in [0, 1]``, ``beta > 0``; ``beta = 1`` is :class:`UnifiedCamera`.

    Valid projection ``Omega = {z > -w(alpha) rho}`` (for ``alpha > 1/2`` the
    projection centre lies outside the ellipsoid ``rho = 1`` and the limit is
    where its view rays touch it, at ``z = -rho / xi`` with ``xi = alpha / (1 - alpha)``).

    Valid unprojection ``Theta``: the whole plane for ``alpha <= 1/2``, else
    ``r^2 <= 1 / (beta (2 alpha - 1))``.  Closed-form inverse
    ``mz = (1 - beta alpha^2 r^2) / (alpha sqrt(1 - (2 alpha - 1) beta r^2) + 1 - alpha)``,
    ray = ``(mx, my, mz)`` normalised.
    """

    model = "extended_unified"
    param_names = ("fx", "fy", "cx", "cy", "alpha", "beta")

    def _validate_params(self) -> None:
        _check_unit_interval("alpha", self._params["alpha"])
        if self._params["beta"] <= 0:
            raise ValueError(f"parameter beta must be > 0, got {self._params['beta']}")

    def _setup(self) -> None:
        self._set("_w", _w(self._params["alpha"]))
        self._set("_image_reach", _ellipsoid_reach(self._params["alpha"], self._params["beta"]))

    def _project_normalized(self, xp: Any, points: Any) -> Tuple[Any, Any, Any]:
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        a, b = self._params["alpha"], self._params["beta"]
        rho = safe_sqrt(xp, b * (x * x + y * y) + z * z)
        den = a * rho + (1.0 - a) * z
        valid = z > -self._w * rho
        return safe_div_inf(xp, x, den), safe_div_inf(xp, y, den), valid

    def _unproject_normalized(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any]:
        return _ellipsoid_unproject(xp, mx, my, self._params["alpha"], self._params["beta"])


# ------------------------------------------------------------------ Double Sphere
@register_model
class DoubleSphere(CameraModel):
    """Double Sphere camera (Usenko, Demmel, Cremers 2018; Basalt / Kalibr ``ds``)::

        d1 = sqrt(x^2 + y^2 + z^2)
        d2 = sqrt(x^2 + y^2 + (xi d1 + z)^2)
        (u, v) = (fx x / (alpha d2 + (1 - alpha)(xi d1 + z)) + cx,  fy y / (...) + cy)

    ``xi in (-1, 1]`` (shift between the two unit spheres; at ``xi = -1`` the
    shifted sphere passes through the projection centre from the front and the
    model degenerates), ``alpha in [0, 1]``.  ``xi = 0`` is :class:`UnifiedCamera`.

    Valid projection ``Omega = {z > -w2 d1}``, ``w1 = w(alpha)``.  The paper
    states ``w2 = (w1 + xi) / sqrt(2 w1 xi + xi^2 + 1)``; that is the exact limit
    only for ``xi = 0`` (UCM) and ``w1 = 1`` (``alpha = 1/2``).  The exact limit -- where the shifted
    point ``(xs, ys, zs + xi)`` meets the UCM condition ``Z = -w1 D``,
    ``D = sqrt(1 + 2 xi zs + xi^2)``, on the unit sphere -- is

        w2 = xi (1 - w1^2) + w1 sqrt(1 - xi^2 (1 - w1^2))      (capped at 1)

    and is what ``valid`` uses.  The two differ by up to a few degrees: for
    ``xi > 0`` the paper's set is smaller than the true one (its rays past the
    paper's limit project and round-trip correctly), for ``xi < 0`` and small
    ``alpha`` it is larger and contains rays whose denominator is negative
    (mirrored, non-injective pixels), which are invalid here.

    Valid unprojection ``Theta``: the whole plane for ``alpha <= 1/2``, else
    ``r^2 <= 1 / (2 alpha - 1)`` (the paper's set), intersected with rays that lie
    in ``Omega`` -- a restriction only at ``xi = 1``, where the sphere's image
    is bounded.  Closed form:
    ``mz = (1 - alpha^2 r^2) / (alpha sqrt(1 - (2 alpha - 1) r^2) + 1 - alpha)``,
    ``k = (mz xi + sqrt(mz^2 + (1 - xi^2) r^2)) / (mz^2 + r^2)``,
    ray = ``(k mx, k my, k mz - xi)`` (already unit length).

    Example:
        >>> import numpy as np, camgeo
        >>> cam = camgeo.DoubleSphere(width=1024, height=1024, fx=350, fy=350,
        ...                           cx=511.5, cy=511.5, xi=-0.1, alpha=0.6)
        >>> ray = np.array([1.0, 0.0, -0.3]) / np.hypot(1.0, 0.3)   # 107 degrees
        >>> uv, ok = cam.project(ray)
        >>> back, ok2 = cam.unproject(uv)
        >>> bool(ok and ok2), np.allclose(back, ray)
        (True, True)
    """

    model = "double_sphere"
    param_names = ("fx", "fy", "cx", "cy", "xi", "alpha")

    def _validate_params(self) -> None:
        xi, a = self._params["xi"], self._params["alpha"]
        if not -1.0 < xi <= 1.0:
            raise ValueError(f"parameter xi must lie in (-1, 1], got {xi}")
        _check_unit_interval("alpha", a)

    def _setup(self) -> None:
        xi, a = self._params["xi"], self._params["alpha"]
        w1 = _w(a)
        # Exact boundary: on the unit sphere, zs = c is valid while the shifted
        # point (xs, ys, c + xi) satisfies the UCM condition Z > -w1 D with
        # D = sqrt(1 + 2 xi c + xi^2).  Squaring gives c^2 + 2 xi (1 - w1^2) c
        # + xi^2 (1 - w1^2) - w1^2 = 0, whose smaller root has Z <= 0.
        c = -xi * (1.0 - w1 * w1) - w1 * math.sqrt(max(0.0, 1.0 - xi * xi * (1.0 - w1 * w1)))
        self._set("_w2", min(1.0, -c))
        self._set("_image_reach", _ellipsoid_reach(a, 1.0))

    def _project_normalized(self, xp: Any, points: Any) -> Tuple[Any, Any, Any]:
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        xi, a = self._params["xi"], self._params["alpha"]
        r2 = x * x + y * y
        d1 = safe_sqrt(xp, r2 + z * z)
        k = xi * d1 + z
        d2 = safe_sqrt(xp, r2 + k * k)
        den = a * d2 + (1.0 - a) * k
        valid = z > -self._w2 * d1
        return safe_div(xp, x, den), safe_div(xp, y, den), valid

    def _unproject_normalized(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any]:
        if self._params["alpha"] <= 0.5:  # Theta is the whole plane: as in _ellipsoid_unproject
            with far_pixels_overflow(xp, mx, my):
                return self._rays(xp, mx, my)
        return self._rays(xp, mx, my)

    def _rays(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any]:
        xi, a = self._params["xi"], self._params["alpha"]
        r2 = mx * mx + my * my
        disc = 1.0 - (2.0 * a - 1.0) * r2
        valid = disc >= 0 if a > 0.5 else xp.ones_like(r2, dtype=xp.bool)
        mz = safe_div(xp, 1.0 - a * a * r2, a * safe_sqrt(xp, disc) + (1.0 - a))
        n1 = mz * mz + r2
        k = safe_div(xp, mz * xi + safe_sqrt(xp, mz * mz + (1.0 - xi * xi) * r2), n1)
        rays = xp.stack([k * mx, k * my, k * mz - xi], axis=-1)
        # Theta is the image of Omega only for |xi| < 1; checking the ray keeps
        # unprojection and projection consistent for xi = +-1 as well.
        valid = valid & (n1 > 0) & (rays[..., 2] > -self._w2)
        return rays, valid
