"""Fitzgibbon's one-parameter division model (COLMAP SIMPLE_DIVISION / DIVISION).

A pixel's normalised point ``m = ((u - cx) / fx, (v - cy) / fy)`` looks along
the ray ``(m_x, m_y, 1 + k |m|^2)`` (closed-form inverse).  Projection solves
``k rho^2 s^2 - z s + 1 = 0`` for the scale ``s`` of ``m = s (x, y)``
(``rho = |(x, y)|``), taking the root on the unfolded branch::

    s = 2 / (z + sqrt(z^2 - 4 k rho^2))

Valid domain:

* ``k <= 0``: every pixel; every ray except straight backwards (for ``k < 0``
  rays beyond 90 degrees have ``1 + k |m|^2 < 0``); ``k = 0`` is the pinhole
  (``z > 0``).
* ``k > 0``: pixels with ``k |m|^2 < 1``; rays with ``z > 0`` and
  ``z^2 > 4 k rho^2``, i.e. incidence below ``atan(1 / (2 sqrt(k)))``, where the
  image folds back.
"""

from __future__ import annotations

import math
from typing import Any, Tuple

import numpy as np

from ._common import radius
from ._solvers import safe_div, safe_div_inf, safe_sqrt
from .base import CameraModel, register_model


@register_model
class Division(CameraModel):
    """Division model camera with one distortion coefficient ``k``.

    Example:
        >>> import numpy as np, camgeo
        >>> cam = camgeo.Division(width=640, height=480, fx=400, fy=400, cx=319.5, cy=239.5, k=-0.2)
        >>> rays, ok = cam.unproject(np.array([[319.5, 239.5], [1719.5, 239.5]]))
        >>> ok.tolist(), rays[0].tolist(), bool(rays[1, 2] < 0)   # 3.5 f off-axis: behind the camera
        ([True, True], [0.0, 0.0, 1.0], True)
    """

    model = "division"
    param_names = ("fx", "fy", "cx", "cy", "k")
    defaults = {"k": 0.0}

    def _setup(self) -> None:
        k = self._params["k"]
        self._set("_image_reach", 1.0 / math.sqrt(k) if k > 0 else math.inf)  # Theta: k r^2 < 1

    def _project_normalized(self, xp: Any, points: Any) -> Tuple[Any, Any, Any]:
        k = self._params["k"]
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        rho = radius(xp, x, y)
        disc2 = z * z - 4.0 * k * rho * rho
        disc = safe_sqrt(xp, disc2)
        front = z >= 0
        # s = 2 / (z + disc); behind the camera z + disc = -4 k rho^2 / (disc - z), so
        # s (x, y) = (x, y) / rho * (disc - z) / (-2 k rho), free of cancellation and underflow
        # (either may overflow where its denominator underflowed -- inf, so invalid)
        s_front = safe_div_inf(xp, xp.full_like(z, 2.0), z + disc)
        back_den = -2.0 * k * rho
        s_back = safe_div_inf(xp, disc - z, back_den)
        ux, uy = safe_div(xp, x, rho), safe_div(xp, y, rho)
        with np.errstate(over="ignore", invalid="ignore"):  # (inf s: inf or NaN, invalid)
            mx = xp.where(front, s_front * x, s_back * ux)
            my = xp.where(front, s_front * y, s_back * uy)
        den_pos = xp.where(front, z + disc > 0, back_den > 0)
        valid = den_pos & (disc2 > 0)
        return mx, my, valid

    def _unproject_normalized(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any]:
        k = self._params["k"]
        with np.errstate(over="ignore"):  # r^2 = inf beyond 1e154 is right: big, and invalid for k > 0
            r2 = mx * mx + my * my
        valid = k * r2 < 1.0 if k > 0 else xp.ones_like(mx, dtype=xp.bool)
        # (m, 1 + k r^2), divided by r when r > 1 so that far pixels do not overflow
        big = r2 > 1.0
        one = xp.ones_like(r2)
        rd = xp.hypot(xp.where(big, mx, one), xp.where(big, my, one))
        sc = xp.where(big, 1.0 / rd, one)
        w = xp.where(big, sc + k * rd, 1.0 + k * xp.where(big, one, r2))  # (0 * inf r^2 would be NaN for k = 0)
        x, y = mx * sc, my * sc
        # |(x, y, w)| without overflow (|w| may be huge) and with finite gradients
        large = xp.abs(w) > 1.0
        wl = xp.where(large, w, xp.ones_like(w))
        ws = xp.where(large, xp.zeros_like(w), w)
        with np.errstate(over="ignore"):  # wl^2 = inf (|w| > 1e154) gives the right 1 + 0
            n = xp.where(
                large, xp.abs(wl) * xp.sqrt(1.0 + (x * x + y * y) / (wl * wl)), xp.sqrt(x * x + y * y + ws * ws)
            )
        return xp.stack([x / n, y / n, w / n], axis=-1), valid
