"""Array-namespace shim: the one place that knows about NumPy versus Torch.

Every camera model is written once against the Python array API
(https://data-apis.org/array-api/) through :func:`namespace`; NumPy arrays and
Torch tensors then flow through the same code and come back in their own
framework, dtype and device.  Torch is never imported here unless the caller
already passed a tensor (so ``import camgeo`` needs NumPy only).
"""

from __future__ import annotations

import contextlib
import math
import numbers
import sys
from typing import Any, Iterator

import numpy as np

__all__ = [
    "namespace",
    "is_torch",
    "as_float_array",
    "no_grad",
    "detach",
    "scalar",
    "to_numpy",
    "real_scalar",
    "single_element",
    "zero_grad_where",
]


def is_torch(x: Any) -> bool:
    """True when ``x`` is a ``torch.Tensor`` (without importing torch)."""
    torch = sys.modules.get("torch")
    return torch is not None and isinstance(x, torch.Tensor)


def namespace(*arrays: Any) -> Any:
    """Array-API namespace of the given arrays (NumPy or Torch).

    Mixing frameworks raises ``TypeError``.
    """
    from array_api_compat import array_namespace

    return array_namespace(*arrays)


_FLOAT_NP = (np.float16, np.float32, np.float64)


def as_float_array(x: Any, name: str, last_dim: int | None = None) -> Any:
    """Validate a floating point array (NumPy or Torch) and return it.

    Python lists and scalars become float64 NumPy arrays.  Integer, boolean and
    complex arrays raise ``TypeError``; a wrong trailing dimension raises
    ``ValueError``.  Both errors name ``name``.
    """
    if is_torch(x):
        if not x.is_floating_point():
            raise TypeError(f"{name} must be a floating point tensor, got dtype {x.dtype}")
    else:
        if not isinstance(x, np.ndarray):
            try:
                x = np.asarray(x, dtype=np.float64)
            except (TypeError, ValueError) as exc:
                raise TypeError(f"{name} must be a float array, got {type(x).__name__}") from exc
        if x.dtype.type not in _FLOAT_NP:
            raise TypeError(f"{name} must be a float16/32/64 array, got dtype {x.dtype}")
    if last_dim is not None and (x.ndim == 0 or x.shape[-1] != last_dim):
        raise ValueError(
            f"{name} must have shape (..., {last_dim}), got {tuple(x.shape)}"
        )
    return x


@contextlib.contextmanager
def no_grad(x: Any) -> Iterator[None]:
    """Disable autograd inside the block when ``x`` is a tensor; no-op for NumPy."""
    if is_torch(x):
        import torch

        with torch.no_grad():
            yield
    else:
        yield


def detach(x: Any) -> Any:
    """``x.detach()`` for tensors, ``x`` itself for NumPy arrays."""
    return x.detach() if is_torch(x) else x


def scalar(xp: Any, value: float, like: Any) -> Any:
    """A 0-d array holding ``value`` with the dtype and device of ``like``."""
    if is_torch(like):
        import torch

        return torch.as_tensor(value, dtype=like.dtype, device=like.device)
    return np.asarray(value, dtype=like.dtype)


def to_numpy(x: Any) -> np.ndarray:
    """Convert an array or tensor to a NumPy array (copying from devices)."""
    if is_torch(x):
        return x.detach().cpu().numpy()
    return np.asarray(x)


def single_element(x: Any, name: str, what: str = "a single number") -> Any:
    """The value of a one-element NumPy array or Torch tensor (any shape), ``x`` itself otherwise.

    More (or no) elements are a ``ValueError``: "``name`` must be ``what``, got an array of shape ...".
    """
    if is_torch(x) or isinstance(x, np.ndarray):
        if (x.numel() if is_torch(x) else x.size) != 1:
            raise ValueError(f"{name} must be {what}, got an array of shape {tuple(x.shape)}")
        return x.item()
    return x


def real_scalar(x: Any, name: str, what: str = "a real number") -> float:
    """``x`` as a finite Python float; ``TypeError`` / ``ValueError`` naming ``name`` otherwise.

    Accepts Python and NumPy numbers and one-element arrays or tensors.  Booleans and
    strings (``"0.1"``) are ``TypeError``; arrays or tensors with several elements are
    ``ValueError`` (one value was expected, not a batch).
    """
    x = single_element(x, name)
    if isinstance(x, (bool, np.bool_)) or not isinstance(x, numbers.Real):
        raise TypeError(f"{name} must be {what}, got {x!r}")
    v = float(x)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return v


def all_true(xp: Any, mask: Any) -> bool:
    """Python bool: whether every element of ``mask`` is true."""
    return bool(xp.all(mask))


def zero_grad_where(x: Any, valid: Any) -> None:
    """Make the gradient reaching ``x`` zero where ``valid`` is False (Torch autograd).

    Invalid entries are replaced by sentinels, but the model math may still have
    overflowed there (a pixel at 1e200), and ``0 * inf`` in the backward pass would
    put NaN into the caller's gradient.  No-op for NumPy and without autograd.
    """
    if is_torch(x) and x.requires_grad:
        import torch

        def hook(g: Any) -> Any:
            return None if g is None else torch.where(valid, g, torch.zeros_like(g))

        x.register_hook(hook)
