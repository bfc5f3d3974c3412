"""The errors and warnings of calibration and estimation from images."""

from __future__ import annotations

__all__ = ["EstimationError", "CalibrationWarning"]


class EstimationError(ValueError):
    """The images do not hold what an estimate needs: no board in any photo, no straight lines, views that
    leave a parameter unobservable.  The message names the cause."""


class CalibrationWarning(UserWarning):
    """A calibration or estimate that ran but deserves a look: a view dropped as an outlier, a parameter
    poorly constrained by the views, a solver that stopped before converging."""
