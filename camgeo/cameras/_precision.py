"""Precision rules that ``CameraModel.project`` / ``unproject`` apply for every model.

* **Half precision.**  float16 and bfloat16 inputs (NumPy or Torch) are computed in float32
  and the results returned in the input's dtype: the models' solvers, tolerances and
  constants need more than half precision's 11 (8) significant bits and its range of
  65504 (a float16 ``clip`` to a table's node count overflows).  A pixel beyond float16's
  range comes back invalid (sentinel ``-1``), never ``inf`` marked valid.
* **Far pixels.**  Where a model's image reaches to infinity, the rays of pixels far outside
  any image approach the edge of its domain (an asymptote: the UCM's ``z = -w d``, a pole of
  OpenCV's rational factor), and their rays -- right to the last bit -- stop resolving the
  pixel.  The rays of valid pixels more than :data:`FAR_M` normalised units from the
  principal point are therefore projected back; those that miss their pixel by more than
  ``sqrt(eps)`` of its distance from the principal point, or do not project, are invalid.
  No real image has such pixels (the corner of a 170 degree pinhole image is at 11.4), so
  images never pay for the check.
"""

from __future__ import annotations

import math
from typing import Any, Optional, Tuple

import numpy as np

from ..backend import detach, is_torch, no_grad
from ._solvers import put_flat, take_flat

#: normalised distance (``max(|mx|, |my|)``) beyond which a valid pixel's ray is projected back
FAR_M = 100.0


def widen_half(x: Any) -> Tuple[Any, Optional[Any]]:
    """``(x in float32, its half dtype)`` for a float16 / bfloat16 array or tensor, else ``(x, None)``."""
    if is_torch(x):
        import torch

        if x.dtype in (torch.float16, torch.bfloat16):
            return x.to(torch.float32), x.dtype
        return x, None
    if isinstance(x, np.ndarray) and x.dtype == np.float16:
        return x.astype(np.float32), x.dtype
    return x, None


def narrow_half(values: Any, valid: Any, half: Any, sentinel: Optional[float]) -> Tuple[Any, Any]:
    """``values`` back in the ``half`` dtype (a no-op for ``None``); entries that overflow it are
    invalid and hold ``sentinel`` (``None``: the values cannot overflow, e.g. unit rays)."""
    if half is None:
        return values, valid
    with np.errstate(over="ignore"):  # (a pixel beyond 65504: inf, made invalid below)
        out = values.to(half) if is_torch(values) else values.astype(half)
    if sentinel is None:
        return out, valid
    xp = _namespace(out)
    valid = valid & xp.isfinite(out[..., 0]) & xp.isfinite(out[..., 1])
    return xp.where(valid[..., None], out, xp.full_like(out, sentinel)), valid


def _namespace(x: Any) -> Any:
    from ..backend import namespace

    return namespace(x)


def resolved_far(cam: Any, xp: Any, u: Any, v: Any, m: Any, rays: Any, valid: Any) -> Any:
    """``valid`` without the far pixels whose rays do not project back onto them (module notes).

    ``u``, ``v``: the (finite) pixel coordinates; ``m``: ``max(|mx|, |my|)`` of each pixel.
    """
    check = valid & (m > FAR_M)
    if not bool(xp.any(check)):
        return valid
    idx = xp.nonzero(xp.reshape(check, (-1,)))[0]
    with no_grad(rays):
        back, ok = cam._project_flat(xp, detach(rays).reshape(-1, 3)[idx])
        uu, vv = take_flat(xp, detach(u), idx), take_flat(xp, detach(v), idx)
        du, dv = uu - cam._params["cx"], vv - cam._params["cy"]
        # in units of the larger offset, so that neither distance overflows (pixels up to 1e308)
        s = xp.maximum(xp.maximum(xp.abs(du), xp.abs(dv)), xp.ones_like(du))
        with np.errstate(over="ignore", invalid="ignore"):  # (a miss by 1e308: inf, not resolved)
            miss = xp.hypot((back[..., 0] - uu) / s, (back[..., 1] - vv) / s)
        tol = math.sqrt(float(np.finfo(np.float32 if _itemsize(du) <= 4 else np.float64).eps))
        good = ok & (miss <= tol * xp.hypot(du / s, dv / s))
    return put_flat(xp, valid, idx, good)


def _itemsize(x: Any) -> int:
    return int(x.element_size()) if is_torch(x) else int(x.dtype.itemsize)
