"""Robust (M-estimator) costs and weights for iteratively reweighted least squares, shared by the solvers of
``camgeo.calib`` (self-calibration, the image circle, Manhattan frames).

A residual ``e`` of scale ``delta`` (Huber) or ``scale`` (Cauchy) gets the weight that makes a weighted
least-squares step an IRLS step of the robust cost.  NumPy only.
"""

from __future__ import annotations

from typing import Tuple, Union

import numpy as np


def huber_weights(e: np.ndarray, delta: float) -> np.ndarray:
    """IRLS weights of the Huber cost: 1 within ``delta`` of zero, ``delta / |e|`` beyond."""
    return np.asarray(np.minimum(1.0, delta / np.maximum(np.abs(e), 1e-300)))


def huber_cost(e: np.ndarray, delta: float) -> np.ndarray:
    """The Huber cost of each residual: ``e^2 / 2`` within ``delta``, ``delta (|e| - delta / 2)`` beyond."""
    a = np.abs(e)
    return np.asarray(np.where(a <= delta, 0.5 * e * e, delta * (a - 0.5 * delta)))


def huber(e: np.ndarray, delta: float) -> Tuple[float, np.ndarray]:
    """``(cost, weights)`` of residuals ``e`` under the Huber cost (:func:`huber_cost` summed, the weights
    of :func:`huber_weights`)."""
    return float(huber_cost(e, delta).sum()), huber_weights(e, delta)


def cauchy_cost(e: np.ndarray, scale: Union[float, np.ndarray]) -> np.ndarray:
    """The Cauchy (Lorentzian) cost of each residual, ``scale^2 / 2 * log(1 + (e / scale)^2)`` (which is
    ``e^2 / 2`` for small ``e``, like the Huber cost)."""
    return np.asarray(0.5 * scale ** 2 * np.log1p((e / scale) ** 2))


def cauchy_weights(e: np.ndarray, scale: Union[float, np.ndarray]) -> np.ndarray:
    """IRLS weights of the Cauchy (Lorentzian) cost ``log(1 + (e / scale)^2)``: ``1 / (1 + (e / scale)^2)``."""
    return np.asarray(1.0 / (1.0 + (e / scale) ** 2))
