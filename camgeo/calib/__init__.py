"""Cameras from images, in one room: boards and their detection, calibration of every model (mono and
rigs), gravity and self-calibration from the straight lines of a photo, and fitting one model to another.

Modules: ``fitting`` (``fit``, ``fit_points``: one model to another or to rays), ``board`` (``Board``,
``load_board``, ``Detection``), ``calibrate`` (``calibrate``, ``calibrate_rig``, ``compare_models``),
``gravity`` (``estimate_gravity``), ``lines`` (edges and great circles on the sphere), ``selfcal``
(``self_calibrate``), ``circle`` (``detect_image_circle``), ``errors``.
"""

from __future__ import annotations

from .._lookup import lazy_exports

# module -> the public names it defines (each imported on first use)
_BY_MODULE = {
    "fitting": ("fit", "fit_points", "FitResult", "FitWarning", "centre_resolution"),
    "errors": ("EstimationError", "CalibrationWarning"),
    "board": ("Board", "Detection", "load_board"),
    "calibrate": ("calibrate", "calibrate_rig", "compare_models", "CalibrationResult", "ModelComparison",
                  "ModelScore", "RigCalibrationResult"),
    "gravity": ("estimate_gravity", "GravityEstimate"),
    "selfcal": ("self_calibrate", "SelfCalibrationResult"),
    "circle": ("detect_image_circle", "ImageCircle"),
}
_EXPORTS = {name: module for module, names in _BY_MODULE.items() for name in names}

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
