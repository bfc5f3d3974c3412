"""OpenCV's full 14-coefficient pinhole distortion model (``cv2.projectPoints``).

With ``x' = x / z``, ``y' = y / z``, ``s = x'^2 + y'^2``::

    g(s) = (1 + k1 s + k2 s^2 + k3 s^3) / (1 + k4 s + k5 s^2 + k6 s^3)
    x'' = x' g + 2 p1 x' y' + p2 (s + 2 x'^2) + s1 s + s2 s^2
    y'' = y' g + p1 (s + 2 y'^2) + 2 p2 x' y' + s3 s + s4 s^2
    (xt, yt, wt) = T(tau_x, tau_y) (x'', y'', 1)           (Scheimpflug tilt)
    (u, v) = (fx xt / wt + cx, fy yt / wt + cy)

``T = [[R22, 0, -R02], [0, R22, -R12], [0, 0, 1]] R`` with
``R = R_y(tau_y) R_x(tau_x)``, ``R_x = [[1, 0, 0], [0, c, s], [0, -s, c]]`` and
``R_y = [[c, 0, -s], [0, 1, 0], [s, 0, c]]`` -- OpenCV's
``computeTiltProjectionMatrix`` convention.

Valid domain (``valid``): ``z > 0``; radial denominator ``1 + k4 s + ... > 0``;
``sqrt(s) < r_max``, the first radius where ``r g(r^2)`` stops increasing or the
denominator vanishes (computed exactly at construction from the polynomial
roots); Jacobian determinant of the distortion ``> 0`` (never folded); tilt
``wt > 0``.  The inverse undoes the tilt in closed form, starts from a 1-D
safeguarded solve of the radial part and finishes with a damped 2-D Newton
iteration with the analytic Jacobian; non-converged pixels are invalid.
"""

from __future__ import annotations

import math
from typing import Any, Optional, Tuple

import numpy as np

from ..backend import all_true, namespace
from ._common import far_pixels_overflow, float32_overflow, radius
from ._solvers import MonotoneInverse, put_flat, safe_div, safe_div_inf, solve_2d, solve_monotonic, take_flat
from .base import CameraModel, register_model

#: radii below exp(_U_LO) are undistorted to double precision; radii above _R_CAP
#: (incidence within 1e-15 rad of 90 degrees) are outside the inverse's range.
_U_LO = -20.0
_R_CAP = 1e15

_DIST = ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x", "tau_y")


def tilt_matrix(tau_x: float, tau_y: float) -> np.ndarray:
    """OpenCV's 3x3 Scheimpflug tilt homography for angles ``tau_x``, ``tau_y`` (radians)."""
    cx, sx = math.cos(tau_x), math.sin(tau_x)
    cy, sy = math.cos(tau_y), math.sin(tau_y)
    rot_x = np.array([[1.0, 0.0, 0.0], [0.0, cx, sx], [0.0, -sx, cx]])
    rot_y = np.array([[cy, 0.0, -sy], [0.0, 1.0, 0.0], [sy, 0.0, cy]])
    r = rot_y @ rot_x
    proj = np.array([[r[2, 2], 0.0, -r[0, 2]], [0.0, r[2, 2], -r[1, 2]], [0.0, 0.0, 1.0]])
    return proj @ r


def tilt_entries(tau_x: Any, tau_y: Any) -> list:
    """:func:`tilt_matrix` as nested lists of arrays (element-wise, differentiable in the angles)."""
    xp = namespace(tau_x, tau_y)
    cx, sx, cy, sy = xp.cos(tau_x), xp.sin(tau_x), xp.cos(tau_y), xp.sin(tau_y)
    r = [[cy, sy * sx, -sy * cx], [0.0 * cx, cx, sx], [sy, -cy * sx, cy * cx]]  # R_y(tau_y) R_x(tau_x)
    proj = [[r[2][2], 0.0, -r[0][2]], [0.0, r[2][2], -r[1][2]], [0.0, 0.0, 1.0]]
    return [[sum(proj[i][k] * r[k][j] for k in range(3)) for j in range(3)] for i in range(3)]


#: the largest ``s = r^2`` the model evaluates (projection and inverse stop at ``r = _R_CAP``):
#: roots of its polynomials beyond it do not change any result
_S_CAP = _R_CAP * _R_CAP


def _first_positive_root(poly: np.polynomial.Polynomial) -> float:
    """Smallest real root in ``(0, _S_CAP]`` of ``poly`` (``inf`` when there is none).

    Leading terms that stay below 1e-30 of the largest other term everywhere on ``[0, _S_CAP]``
    are dropped first: they move no root there by a representable amount, and a subnormal
    leading coefficient (``k6 = 5e-324``) would make the companion matrix overflow.
    """
    coef = np.trim_zeros(poly.coef, "b")
    size = np.abs(coef) * _S_CAP ** np.arange(coef.size, dtype=np.float64)  # (<= 1e36 * 1e180: finite)
    while coef.size > 1 and size[-1] < 1e-30 * size[:-1].max():
        coef, size = coef[:-1], size[:-1]
    if coef.size <= 1:
        return math.inf
    best = math.inf
    for root in np.polynomial.Polynomial(coef).roots():
        re, im = float(root.real), float(root.imag)
        if abs(im) <= 1e-9 * max(1.0, abs(re)) and 0 < re <= _S_CAP:
            best = min(best, re)
    return best


@register_model
class OpenCV(CameraModel):
    """OpenCV pinhole camera with rational radial, tangential, thin prism and tilt terms.

    Parameter names follow ``cv2.calibrateCamera``; ``distCoeffs`` order is
    ``(k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, tau_x, tau_y)``
    (:meth:`dist_coeffs`).  COLMAP SIMPLE_RADIAL / RADIAL / OPENCV / FULL_OPENCV
    are special cases (see :func:`camgeo.from_colmap`).

    Example:
        >>> import numpy as np, camgeo
        >>> cam = camgeo.OpenCV(width=640, height=480, fx=500, fy=500, cx=319.5, cy=239.5, k1=-0.1)
        >>> uv, ok = cam.project(np.array([[0.2, 0.0, 1.0], [0.0, 0.0, -1.0]]))
        >>> uv.round(6).tolist(), ok.tolist()
        ([[419.1, 239.5], [-1.0, -1.0]], [True, False])
        >>> rays, ok = cam.unproject(uv[:1])
        >>> bool(np.allclose(rays * np.sqrt(1.04), [0.2, 0.0, 1.0]))
        True
    """

    model = "opencv"
    param_names = ("fx", "fy", "cx", "cy", *_DIST)
    defaults = {name: 0.0 for name in _DIST}

    def _validate_params(self) -> None:
        p = self._params
        for name in ("tau_x", "tau_y"):
            if not abs(p[name]) < math.pi / 2:
                raise ValueError(f"parameter {name} must lie in (-pi/2, pi/2), got {p[name]}")

    def _bind_constants(self) -> None:
        p = self._params
        self._set("_radial_only", False)
        self._set("_rational", True)
        self._set("_prism", True)
        self._set("_tilt", tilt_entries(p["tau_x"], p["tau_y"]))

    def dist_coeffs(self) -> np.ndarray:
        """OpenCV ``distCoeffs`` vector (14 entries) for ``cv2.projectPoints``."""
        return np.array([self._params[n] for n in _DIST], dtype=np.float64)

    def _setup(self) -> None:
        p = self._params
        num = np.polynomial.Polynomial([1.0, p["k1"], p["k2"], p["k3"]])
        den = np.polynomial.Polynomial([1.0, p["k4"], p["k5"], p["k6"]])
        s = np.polynomial.Polynomial([0.0, 1.0])
        # d/dr [r N(r^2) / D(r^2)] * D^2 as a polynomial in s = r^2
        slope = (num + 2 * s * num.deriv()) * den - 2 * s * num * den.deriv()
        s_max = min(_first_positive_root(slope), _first_positive_root(den))
        self._set("r_max", math.sqrt(s_max) if math.isfinite(s_max) else math.inf)
        self._set("_s_max", s_max)
        self._set("_radial_only", all(p[n] == 0.0 for n in ("p1", "p2", "s1", "s2", "s3", "s4")))
        self._set("_rational", any(p[n] != 0.0 for n in ("k4", "k5", "k6")))
        self._set("_prism", any(p[n] != 0.0 for n in ("s1", "s2", "s3", "s4")))
        tilted = p["tau_x"] != 0.0 or p["tau_y"] != 0.0
        tilt = tilt_matrix(p["tau_x"], p["tau_y"])
        self._set("_tilt", tilt.tolist() if tilted else None)
        self._set("_tilt_inv", np.linalg.inv(tilt).tolist() if tilted else None)
        # Largest distorted radius any point of the valid disc can reach: the radial
        # peak plus a bound on the tangential / prism displacement.  Pixels beyond it
        # provably have no preimage and skip the 2-D iteration.
        reach = math.inf
        if math.isfinite(s_max) and den(s_max) > 0:  # (den(s_max) = 0: the radial factor is unbounded)
            g_peak = num(s_max) / den(s_max)
            if math.isfinite(g_peak):
                tang = math.hypot(abs(p["p1"]) + 3 * abs(p["p2"]), 3 * abs(p["p1"]) + abs(p["p2"])) * s_max
                prism = math.hypot(
                    abs(p["s1"]) * s_max + abs(p["s2"]) * s_max**2, abs(p["s3"]) * s_max + abs(p["s4"]) * s_max**2
                )
                reach = math.sqrt(s_max) * g_peak + tang + prism
        self._set("_reach", reach * (1.0 + 1e-9))
        # range of the log-space radial solve (see _unproject_normalized)
        self._set("_v_upper", math.log(min(self.r_max, _R_CAP)) - _U_LO)
        self._set("_r_seed", min(self.r_max, _R_CAP) * (1.0 - 1e-9))

    # ----------------------------------------------------------- distortion
    def _radial(self, s: Any) -> Tuple[Any, Any, Any]:
        """``(g, dg/ds, denominator)`` of the rational radial factor."""
        p = self._params
        num = 1.0 + s * (p["k1"] + s * (p["k2"] + s * p["k3"]))
        dnum = p["k1"] + s * (2.0 * p["k2"] + s * 3.0 * p["k3"])
        if not self._rational:  # (the common case; the solvers evaluate this a lot)
            return num, dnum, 1.0
        den = 1.0 + s * (p["k4"] + s * (p["k5"] + s * p["k6"]))
        dden = p["k4"] + s * (2.0 * p["k5"] + s * 3.0 * p["k6"])
        den_safe = den + (den == 0)  # (bool keeps the dtype)
        g = num / den_safe
        dg = (dnum * den - num * dden) / (den_safe * den_safe)
        return g, dg, den

    def _distort(self, x: Any, y: Any) -> Tuple[Any, Any, Any, Any, Any, Any]:
        """Undistorted ``(x', y')`` -> ``(x'', y'')`` and its Jacobian."""
        p = self._params
        p1, p2 = p["p1"], p["p2"]
        s = x * x + y * y
        g, dg, _ = self._radial(s)
        xx, yy, xy = x * x, y * y, x * y
        xd = x * g + 2.0 * p1 * xy + p2 * (s + 2.0 * xx)
        yd = y * g + p1 * (s + 2.0 * yy) + 2.0 * p2 * xy
        off = 2.0 * xy * dg + 2.0 * p1 * x + 2.0 * p2 * y
        a = g + 2.0 * xx * dg + 2.0 * p1 * y + 6.0 * p2 * x
        d = g + 2.0 * yy * dg + 6.0 * p1 * y + 2.0 * p2 * x
        if not self._prism:
            return xd, yd, a, off, off, d
        ps_x = p["s1"] + 2.0 * p["s2"] * s
        ps_y = p["s3"] + 2.0 * p["s4"] * s
        xd = xd + s * (p["s1"] + p["s2"] * s)
        yd = yd + s * (p["s3"] + p["s4"] * s)
        return xd, yd, a + 2.0 * x * ps_x, off + 2.0 * y * ps_x, off + 2.0 * x * ps_y, d + 2.0 * y * ps_y

    def _inside(self, x: Any, y: Any) -> Any:
        """Domain test on the undistorted plane (monotonic radius, no fold)."""
        s = x * x + y * y
        ok = s < self._s_max
        if self._rational:
            ok = ok & (self._radial(s)[2] > 0)
        if not self._radial_only:
            _, _, a, b, c, d = self._distort(x, y)
            ok = ok & (a * d - b * c > 0)
        return ok

    def _radial_f(self, r: Any) -> Tuple[Any, Any]:
        """``r g(r^2)`` and its derivative (the radial distortion of a radius)."""
        g, dg, _ = self._radial(r * r)
        return r * g, g + 2.0 * r * r * dg

    def _radial_table(self) -> Optional[MonotoneInverse]:
        """Tabulated inverse of :meth:`_radial_f` over the radii an image can need
        (built on first use; ``None`` where the radial part cannot be tabulated)."""
        tab = self.__dict__.get("_radial_tab", False)
        if tab is False:
            p = self._params
            # normalised radius of the farthest image corner, with a margin
            reach = 2.0 * math.hypot(max(p["cx"] + 0.5, self.width - 0.5 - p["cx"]) / p["fx"],
                                     max(p["cy"] + 0.5, self.height - 0.5 - p["cy"]) / p["fy"])
            upper = min(self.r_max * (1.0 - 1e-9), max(reach, 2.0), _R_CAP)
            try:
                tab = MonotoneInverse(self._radial_f, upper)
            except ValueError:
                tab = None
            self._set("_radial_tab", tab)
        return tab

    def _radial_log(self, xp: Any, rho: Any) -> Tuple[Any, Any]:
        """Solve ``r g(r^2) = rho`` in log space (any radius up to ``R_CAP``).

        In log space the map is close to linear (slope 1 at the centre, ~7 far
        out), so Newton converges fast from anywhere and the residual test is
        relative.  ``rho`` must be ``>= exp(U_LO)``.
        """

        def radial(v: Any) -> Tuple[Any, Any]:
            r = xp.exp(v + _U_LO)
            g, dg, _ = self._radial(r * r)
            g = xp.where(g > 0, g, xp.full_like(g, 1e-300))
            with np.errstate(over="ignore"):  # at a pole of g (k4..k6 < 0) the slope is inf: a zero Newton step
                slope = 1.0 + 2.0 * r * r * dg / g
            return v + _U_LO + xp.log(g), slope

        with float32_overflow(rho):  # radii up to R_CAP = 1e15: finite in float64, not in float32
            v, ok = solve_monotonic(xp, radial, xp.log(rho), self._v_upper, x0=xp.log(rho) - _U_LO)
        ok = ok & (v < self._v_upper)
        v = xp.where(ok, v, xp.zeros_like(v))  # failed entries may have left the range
        return xp.exp(v + _U_LO), ok

    def _radial_inverse(self, xp: Any, rho: Any, valid: Any) -> Tuple[Any, Any]:
        """Undistorted radius ``r`` with ``r g(r^2) = rho`` and whether it converged.

        The dense table (:class:`~camgeo.cameras._solvers.MonotoneInverse`) serves every
        radius it covers; the rest (and radii below ``exp(U_LO)``, where ``r = rho``
        to double precision) go through the log-space solve.  Entries outside
        ``valid`` come back not converged.
        """
        tiny = rho < math.exp(_U_LO)
        tab = self._radial_table()
        if tab is None:
            far = valid & ~tiny
            r, ok = xp.zeros_like(rho), tiny
        else:
            far = valid & ~tiny & (rho > tab.y_max)
            r, ok = tab(xp, xp.where(far | ~valid, xp.zeros_like(rho), rho))
            ok = (ok & ~far) | tiny
            if tab.upper >= self.r_max * (1.0 - 2e-9):
                # the table reaches the fold: past its end there is no radial preimage
                far = far & ~far
        if not all_true(xp, ~far):
            idx = xp.nonzero(xp.reshape(far, (-1,)))[0]
            r2, ok2 = self._radial_log(xp, take_flat(xp, rho, idx))
            r, ok = put_flat(xp, r, idx, r2), put_flat(xp, ok, idx, ok2)
        if math.isfinite(self.r_max):
            # no radial preimage (past the peak): the best 2-D seed is next to the fold
            r = xp.where(ok, r, xp.full_like(r, self._r_seed))
        return r, ok & valid

    # ------------------------------------------------------------- model ops
    def _project_normalized(self, xp: Any, points: Any) -> Tuple[Any, Any, Any]:
        # the polynomials are evaluated up to s = 1e30: finite in float64, not always in float32
        with float32_overflow(points):
            return self._project_points(xp, points)

    def _project_points(self, xp: Any, points: Any) -> Tuple[Any, Any, Any]:
        z = points[..., 2]
        # x / z overflows where z underflowed (within 1e-308 rad of 90 degrees): inf, invalid
        x = safe_div_inf(xp, points[..., 0], z)
        y = safe_div_inf(xp, points[..., 1], z)
        # evaluate the polynomials only where they can be valid (no overflow, finite gradients)
        if isinstance(self._s_max, float):
            s_lim = min(self._s_max, 1e30)
            r_lim = math.sqrt(s_lim)
        else:  # batched: one limit per camera
            s_lim = xp.minimum(self._s_max, xp.full_like(self._s_max, 1e30))
            r_lim = xp.sqrt(s_lim)
        pre = (z > 0) & (xp.abs(x) < r_lim) & (xp.abs(y) < r_lim)
        x = xp.where(pre, x, xp.zeros_like(x))
        y = xp.where(pre, y, xp.zeros_like(y))
        pre = pre & (x * x + y * y < s_lim)
        valid = pre & self._inside(x, y)
        if self._radial_only:
            g, _, _ = self._radial(x * x + y * y)
            xd, yd = x * g, y * g
        else:
            xd, yd, *_ = self._distort(x, y)
        if self._tilt is not None:
            t = self._tilt
            xt = t[0][0] * xd + t[0][1] * yd + t[0][2]
            yt = t[1][0] * xd + t[1][1] * yd + t[1][2]
            wt = t[2][0] * xd + t[2][1] * yd + t[2][2]
            valid = valid & (wt > 0)
            xd, yd = safe_div(xp, xt, wt), safe_div(xp, yt, wt)
        return xd, yd, valid

    def _unproject_normalized(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any]:
        if isinstance(self._reach, float) and math.isfinite(self._reach):
            return self._unproject_plane(xp, mx, my)
        # an unbounded image (no fold, e.g. prism terms alone): pixels up to 1e308 reach the 2-D Newton
        # solve, whose squares overflow beyond ~1e150 (invalid: not converged) -- expected, not warned about
        with far_pixels_overflow(xp, mx, my):
            return self._unproject_plane(xp, mx, my)

    def _unproject_plane(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any]:
        valid = xp.ones_like(mx, dtype=xp.bool)
        if self._tilt_inv is not None:
            t = self._tilt_inv
            q0 = t[0][0] * mx + t[0][1] * my + t[0][2]
            q1 = t[1][0] * mx + t[1][1] * my + t[1][2]
            q2 = t[2][0] * mx + t[2][1] * my + t[2][2]
            valid = q2 > 0
            mx, my = safe_div(xp, q0, q2), safe_div(xp, q1, q2)
        rho = radius(xp, mx, my)
        valid = valid & (rho <= self._reach)
        mx = xp.where(valid, mx, xp.zeros_like(mx))
        my = xp.where(valid, my, xp.zeros_like(my))
        rho = xp.where(valid, rho, xp.zeros_like(rho))
        tiny = rho < math.exp(_U_LO)
        r, ok = self._radial_inverse(xp, rho, valid)
        r = xp.where(tiny, rho, r)
        inv_rho = 1.0 / xp.where(rho > 0, rho, xp.ones_like(rho))
        if self._radial_only:
            valid = valid & ok
            n = xp.sqrt(1.0 + r * r)
            # r / rho is exactly 1 near the centre (keeps the gradient right there)
            k = xp.where(tiny, xp.ones_like(r), r * inv_rho) / n
            return xp.stack([k * mx, k * my, 1.0 / n], axis=-1), valid
        # seed strictly inside the monotonic disc; the Newton steps stay inside it
        scale = xp.minimum(r, xp.full_like(r, self._r_seed)) * inv_rho
        s_max = self._s_max

        def disc(x: Any, y: Any) -> Any:
            return x * x + y * y < s_max

        x, y, ok = solve_2d(xp, self._distort, mx, my, x0=mx * scale, y0=my * scale, inside=disc, patience=6)
        if not all_true(xp, ok | ~valid):
            # next to the fold the radial seed can sit where the Jacobian vanishes:
            # retry those pixels (only) from the distorted point itself
            idx = xp.nonzero(xp.reshape(~ok & valid, (-1,)))[0]
            sx, sy = take_flat(xp, mx, idx), take_flat(xp, my, idx)
            x2, y2, ok2 = solve_2d(xp, self._distort, sx, sy, inside=disc, patience=6)
            x, y = put_flat(xp, x, idx, x2), put_flat(xp, y, idx, y2)
            ok = put_flat(xp, ok, idx, ok2)
        valid = valid & ok
        # (a pixel the solve did not converge for may have left it anywhere, up to overflow: invalid)
        x, y = xp.where(valid, x, xp.zeros_like(x)), xp.where(valid, y, xp.zeros_like(y))
        valid = valid & self._inside(x, y)
        n = xp.sqrt(x * x + y * y + 1.0)
        return xp.stack([x / n, y / n, 1.0 / n], axis=-1), valid
