"""An equisolid fisheye camera model, registered with camgeo through the ``camgeo.camera_models``
entry point of this package's ``pyproject.toml`` -- camgeo itself is not touched.

    theta = angle of the point from +z,   r = 2 sin(theta / 2)   (normalised image plane)
    (u, v) = (fx r cos(phi) + cx, fy r sin(phi) + cy)

Closed forms both ways, written with unit vectors so that nothing divides by the radius:
``m = (x, y) * sqrt(2 / (|X| (|X| + z)))`` and ``ray = (mx q, my q, 1 - r^2 / 2)`` with
``q = sqrt(1 - r^2 / 4)`` (a unit vector: ``r^2 q^2 + (1 - r^2/2)^2 = 1``).  The domain is
``theta < THETA_MAX`` (170 degrees, ``r < 2 sin(85 deg)``): the mapping is monotonic up to 180
degrees, but towards the circle ``r = 2`` (every pixel of which is the one direction straight
behind) the inverse loses precision as ``1 / cos(theta / 2)`` -- camgeo.testing's round trip found
that.  No real equisolid lens sees beyond ~ 120 degrees.  Camera frame x right, y down, z forward;
pixels with the top-left pixel's centre at (0, 0).
"""

from __future__ import annotations

import math
from typing import Any, Tuple

from camgeo import CameraModel

#: The largest incidence angle of the model's domain (radians).
THETA_MAX = math.radians(170.0)
_COS_MAX = math.cos(THETA_MAX)
_R2_MAX = (2.0 * math.sin(THETA_MAX / 2)) ** 2


class Equisolid(CameraModel):
    """Equisolid-angle fisheye (``r = 2 f sin(theta / 2)``): parameters fx, fy, cx, cy (pixels).

    Example:
        >>> import numpy as np
        >>> cam = Equisolid(width=1280, height=960, fx=400.0, fy=400.0, cx=639.5, cy=479.5)
        >>> uv, ok = cam.project(np.array([1.0, 0.0, 0.0]))   # 90 degrees: r = 2 sin(45 deg)
        >>> round(float(uv[0] - 639.5) / 400.0, 6), bool(ok)
        (1.414214, True)
    """

    model = "equisolid"
    param_names = ("fx", "fy", "cx", "cy")

    def _project_normalized(self, xp: Any, points: Any) -> Tuple[Any, Any, Any]:
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        rho2 = x * x + y * y
        n2 = rho2 + z * z
        one = xp.ones_like(z)
        n = xp.sqrt(xp.where(n2 > 0, n2, one))
        # |X| + z without cancellation behind the camera: rho^2 / (|X| - z) there
        front = z >= 0
        npz = xp.where(front, n + z, rho2 / xp.where(front, one, n - z))
        valid = (n2 > 0) & (z > _COS_MAX * n) & (npz > 0)
        k = xp.sqrt(2.0 / (n * xp.where(valid, npz, one)))
        return x * k, y * k, valid

    def _unproject_normalized(self, xp: Any, mx: Any, my: Any) -> Tuple[Any, Any]:
        # every valid pixel has |mx|, |my| < 2: farther ones (up to 1e308) never reach the squares
        near = (xp.abs(mx) < 2.0) & (xp.abs(my) < 2.0)
        mx, my = xp.where(near, mx, xp.zeros_like(mx)), xp.where(near, my, xp.zeros_like(my))
        r2 = mx * mx + my * my
        valid = near & (r2 < _R2_MAX)
        q = xp.sqrt(xp.where(valid, 1.0 - 0.25 * r2, xp.ones_like(r2)))
        rays = xp.stack([mx * q, my * q, 1.0 - 0.5 * r2], axis=-1)
        return rays, valid

    @classmethod
    def testing_spec(cls) -> Any:
        """The camgeo.testing hook: realistic equisolid lenses (150-220 degree across the image width)."""
        from camgeo.testing import ModelSpec

        return ModelSpec(example=dict(width=1280, height=960, fx=400.0, fy=399.6, cx=641.3, cy=478.2),
                         edge_deg=(60.0, 110.0), must_deg=169.0, probe_deg=180.0,
                         max_incidence_deg=170.0)
