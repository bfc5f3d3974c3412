"""Cameras from images, in one room: boards and their detection, calibration of every model (mono and
rigs), gravity and self-calibration from the straight lines of a photo, and fitting one model to another.

Modules: ``fitting`` (``fit``, ``fit_points``: one model to another or to rays), ``board`` (``Board``,
``load_board``, ``Detection``), ``calibrate`` (``calibrate``, ``calibrate_rig``, ``compare_models``),
``gravity`` (``estimate_gravity``), ``lines`` (edges and great circles on the sphere), ``selfcal``
(``self_calibrate``), ``circle`` (``detect_image_circle``), ``errors``.
"""

from __future__ import annotations

from .._lookup import lazy_exports

_EXPORTS = {
    "fit": "fitting",
    "fit_points": "fitting",
    "FitResult": "fitting",
    "FitWarning": "fitting",
    "centre_resolution": "fitting",
    "EstimationError": "errors",
    "CalibrationWarning": "errors",
    "Board": "board",
    "Detection": "board",
    "load_board": "board",
    "calibrate": "calibrate",
    "calibrate_rig": "calibrate",
    "compare_models": "calibrate",
    "CalibrationResult": "calibrate",
    "estimate_gravity": "gravity",
    "GravityEstimate": "gravity",
    "self_calibrate": "selfcal",
    "SelfCalibrationResult": "selfcal",
    "detect_image_circle": "circle",
    "ImageCircle": "circle",
}

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
