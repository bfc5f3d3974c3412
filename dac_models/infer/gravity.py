"""Gravity for the predictor: ``pitch="auto"`` / ``roll="auto"`` estimated from the image's straight lines.

DAC places every image on the ERP sphere by its gravity (``R_erp_from_cam = R_x(pitch) @ R_z(roll)``).
A user without an IMU passes ``"auto"``: :func:`resolve_gravity` asks
:func:`camgeo.estimate_gravity` for the up direction of the image and takes its pitch and roll (only
the angles asked for: ``pitch="auto", roll=0.0`` keeps the roll given).  An image without usable
structure does not stop a run: the predictor warns (:class:`GravityWarning`), falls back to a level
camera for the angles asked for, and says so in :attr:`GravityInfo.source` (and in the ``*_meta.json``
files that ``dac predict`` writes).

For sequences :class:`GravitySmoother` keeps one up direction across frames: each frame's estimate
is a vote weighted by its confidence, the previous direction is the estimator's prior (so a frame
cannot flip the camera upside down), and the angles are rounded to ``step_deg`` so that a steady
camera reuses one inference plan instead of building a new one per frame.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from typing import TYPE_CHECKING, Any, Dict, Optional, Tuple

import numpy as np

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel

__all__ = ["AUTO", "GravityInfo", "GravityWarning", "GravitySmoother", "is_auto", "resolve_gravity"]

#: The value of ``pitch`` / ``roll`` that asks for an estimate from the image.
AUTO = "auto"


class GravityWarning(UserWarning):
    """Gravity could not be estimated from an image; the angles asked for fell back to a level camera."""


def is_auto(value: Any) -> bool:
    """``value`` is the string ``"auto"`` (any other string is left for the angle checks to reject)."""
    return isinstance(value, str) and value.strip().lower() == AUTO


@dataclasses.dataclass(frozen=True)
class GravityInfo:
    """The pitch and roll a prediction used, and where they came from.

    Attributes:
        pitch: radians, up positive (``R_erp_from_cam = R_x(pitch) @ R_z(roll)``).
        roll: radians.
        source: ``"given"`` (both angles passed as numbers), ``"estimated"`` (at least one angle
            from :func:`camgeo.estimate_gravity`), ``"smoothed"`` (a sequence's running estimate),
            or ``"level"`` (asked for but not estimable: the angles asked for are 0).
        confidence: the estimator's confidence in ``[0, 1]`` (``None`` when nothing was estimated).
        reason: why the estimate failed (``source == "level"``), else ``None``.
    """

    pitch: float
    roll: float
    source: str = "given"
    confidence: Optional[float] = None
    reason: Optional[str] = None

    def to_dict(self) -> Dict[str, Any]:
        """The JSON form written to ``*_meta.json`` (angles in degrees)."""
        out: Dict[str, Any] = {"source": self.source, "pitch_deg": math.degrees(self.pitch),
                               "roll_deg": math.degrees(self.roll)}
        if self.confidence is not None:
            out["confidence"] = float(self.confidence)
        if self.reason is not None:
            out["reason"] = self.reason
        return out


def _estimate(image: np.ndarray, camera: CameraModel, mask: Any, prior_up: Any) -> Tuple[Optional[Any], str]:
    """camgeo's estimate of ``image``, or ``(None, reason)`` when the image does not hold one."""
    import camgeo

    kwargs: Dict[str, Any] = {"prior_up": prior_up}
    if mask is not None:
        kwargs["mask"] = mask
    try:
        return camgeo.estimate_gravity(image, camera, **kwargs), ""
    except camgeo.EstimationError as exc:
        return None, str(exc)


def _fallback(pitch: Any, roll: Any, reason: str, where: str) -> GravityInfo:
    warnings.warn(f"gravity{where}: {reason}; assuming a level camera for "
                  f"{' and '.join(n for n, v in (('pitch', pitch), ('roll', roll)) if is_auto(v))}",
                  GravityWarning, stacklevel=4)
    return GravityInfo(0.0 if is_auto(pitch) else float(pitch), 0.0 if is_auto(roll) else float(roll),
                       "level", None, reason)


def resolve_gravity(image: Any, camera: CameraModel, pitch: Any, roll: Any, *, mask: Any = None,
                    prior_up: Any = None, where: str = "") -> GravityInfo:
    """The pitch and roll to use for ``image``: the numbers given, or an estimate where one is ``"auto"``.

    Args:
        image: the image as the predictor read it (``(H, W, 3)`` RGB array).
        camera: its camgeo camera.
        pitch: radians, or ``"auto"``.
        roll: radians, or ``"auto"``.
        mask: optional boolean ``(H, W)`` mask of usable pixels (passed to the estimator).
        prior_up: the up direction expected (camera frame), e.g. the previous frame's.
        where: how a warning names the image (``" of frame 12"``).

    Returns:
        :class:`GravityInfo`; numbers are returned as given (their range is checked by the
        predictor), estimates come with their confidence.
    """
    if not (is_auto(pitch) or is_auto(roll)):
        return GravityInfo(pitch, roll)
    est, reason = _estimate(np.asarray(image), camera, mask, prior_up)
    if est is None:
        return _fallback(pitch, roll, reason, where)
    return GravityInfo(float(est.pitch) if is_auto(pitch) else pitch, float(est.roll) if is_auto(roll) else roll,
                       "estimated", float(est.confidence))


class GravitySmoother:
    """One up direction for a sequence: per-frame estimates averaged on the sphere, rounded for plan reuse.

    Args:
        pitch: radians or ``"auto"`` (the angles given stay fixed).
        roll: radians or ``"auto"``.
        every: estimate on every ``every``-th frame this smoother sees (the others reuse the running value).
        alpha: weight of a new estimate of confidence 1 against the running direction (``0 < alpha <= 1``);
            a frame's weight is ``alpha * confidence``, and the first estimate is taken whole.
        step_deg: the angles handed to the predictor are rounded to this step (0: not rounded).
    """

    def __init__(self, pitch: Any, roll: Any, *, every: int = 1, alpha: float = 0.3, step_deg: float = 0.25) -> None:
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every must be a positive integer, got {every!r}")
        if not 0.0 < alpha <= 1.0:
            raise ValueError(f"alpha must lie in (0, 1], got {alpha!r}")
        if not (math.isfinite(step_deg) and step_deg >= 0):
            raise ValueError(f"step_deg must be a finite number >= 0, got {step_deg!r}")
        self.pitch, self.roll = pitch, roll
        self.every, self.alpha, self.step = every, alpha, math.radians(step_deg)
        self.up: Optional[np.ndarray] = None  # the running direction (camera frame)
        self.seen = 0
        self._last: Optional[GravityInfo] = None

    @property
    def active(self) -> bool:
        """Whether anything is estimated (``pitch`` or ``roll`` is ``"auto"``)."""
        return is_auto(self.pitch) or is_auto(self.roll)

    def _round(self, a: float) -> float:
        return round(a / self.step) * self.step if self.step else a

    def update(self, image: Any, camera: CameraModel, *, mask: Any = None, where: str = "") -> GravityInfo:
        """The gravity of the next frame (``image``), folding its estimate into the running direction."""
        if not self.active:
            return GravityInfo(self.pitch, self.roll)
        due = self.seen % self.every == 0
        self.seen += 1
        if not due and self._last is not None:
            return self._last
        est, reason = _estimate(np.asarray(image), camera, mask, self.up)
        if est is None:
            if self.up is None:  # nothing to carry on with yet
                self._last = _fallback(self.pitch, self.roll, reason, where)
                return self._last
            warnings.warn(f"gravity{where}: {reason}; keeping the sequence's running estimate", GravityWarning,
                          stacklevel=2)
        else:
            u = np.asarray(est.up, dtype=np.float64).reshape(3)
            w = 1.0 if self.up is None else self.alpha * float(np.clip(est.confidence, 0.0, 1.0))
            s = u if self.up is None else (1.0 - w) * self.up + w * u
            self.up = s / np.linalg.norm(s)
        from camgeo.calib.gravity import pitch_roll_from_up

        p, r = pitch_roll_from_up(self.up)
        self._last = GravityInfo(self._round(p) if is_auto(self.pitch) else self.pitch,
                                 self._round(r) if is_auto(self.roll) else self.roll, "smoothed",
                                 None if est is None else float(est.confidence))
        return self._last
