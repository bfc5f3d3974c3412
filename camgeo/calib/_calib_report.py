"""What a calibration can say about itself: parameter standard deviations, observability, summary text.

The covariance of the global parameters is ``sigma^2 S0^-1``, with ``S0`` the reduced (poses
eliminated) normal matrix at the solution and ``sigma`` the residuals' standard deviation per axis
(robustly weighted, per degree of freedom) -- what Kalibr and OpenCV report as the parameters'
standard deviations.

Observability is judged from ``S0`` itself, not from counting views:

* a (numerically) singular ``S0`` -- eigenvalue ratio below ``1e-12`` after scaling by the diagonal
  of ``J^T J`` -- means a direction of the parameters that the corners do not see at all; its
  eigenvector names the parameters;
  (a direction the intrinsics alone do not see either is a redundancy of the model, not a lack of
  views, and is left out);
* otherwise the standard deviations at ``max(sigma, 0.1 px)`` of noise of what the views must fix: the
  focal length at the centre (the centre resolution, pixels per radian: ``fx`` for a pinhole,
  ``fx / (1 + xi)`` for a Double Sphere) uncertain by more than 5 % or a principal point by more than
  5 % of the image side is an :class:`~camgeo.calib.errors.EstimationError`; above 1 % a
  :class:`~camgeo.calib.errors.CalibrationWarning`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

from ._calib_solver import Loss, Problem, State, active_mask, covariance_unscaled, normal_equations
from .errors import EstimationError

_SINGULAR = 1e-12
_FOCAL = ("fx", "fy")
_CENTRE = ("cx", "cy")


@dataclass
class Analysis:
    """Covariance of the free parameters (in ``names`` order), their std, the noise estimate, and the
    observability findings (``warnings``; ``error`` when the calibration must not be returned)."""

    names: List[str]
    covariance: np.ndarray
    std: Dict[str, float]
    sigma: float
    warnings: List[str] = field(default_factory=list)
    error: Optional[str] = None


def _null_message(names: Sequence[str], vec: np.ndarray, n_frames: int) -> Tuple[str, bool]:
    """The cause named by a null vector of the normal matrix; ``True`` when it is fatal."""
    involved = [n for n, v in zip(names, vec) if abs(v) > 0.25]
    base = [n.split(".")[-1] for n in involved]
    along = f"(the normal matrix is singular along {', '.join(involved)})"
    few = f"only {n_frames} view{'s' if n_frames != 1 else ''}: " if n_frames < 3 else ""
    focal, centre = any(n in _FOCAL for n in base), any(n in _CENTRE for n in base)
    if focal and centre:
        return (f"the focal length and the principal point are not both observable from these views {along}: "
                f"{few}take more views, with the board tilted 30-60 degrees about different axes"), True
    if focal:
        return (f"the focal length is not observable from these views {along}: {few}the boards are parallel to "
                "the image plane or otherwise leave the focal length to the board distance; tilt the board by "
                "30-60 degrees in several views"), True
    if centre:
        return (f"the principal point is not observable from these views {along}: {few}add views with the board "
                "tilted about both axes and spread over the image"), True
    return (f"parameters {', '.join(involved)} are not determined by these views: hold them with "
            f"fix={tuple(base)!r} or add views that cover the image edges"), False


@dataclass
class CameraPart:
    """One camera of the analysis: its name prefix (``""`` or ``"cam1."``), the camera and the positions
    of its free parameters among the global parameters."""

    prefix: str
    camera: Any
    free: List[str]
    index: List[int]


def _centre_gradient(part: CameraPart) -> np.ndarray:
    """``(2, F)``: derivatives of the centre resolution (pixels per radian, x and y) by the free parameters."""
    from .fitting import centre_resolution

    cam, p = part.camera, dict(part.camera.params)
    base = np.array(centre_resolution(cam))
    out = np.zeros((2, len(part.free)))
    for j, n in enumerate(part.free):
        h = 1e-6 * max(abs(p[n]), 1e-2)
        try:
            out[:, j] = (np.array(centre_resolution(cam.replace(**{n: p[n] + h}))) - base) / h
        except ValueError:
            out[:, j] = (base - np.array(centre_resolution(cam.replace(**{n: p[n] - h})))) / h
    return out


def _std_findings(parts: Sequence[CameraPart], cov1: np.ndarray, noise: float) -> Tuple[List[str], Optional[str]]:
    """Warnings and the fatal finding from the uncertainty (at ``noise`` px) of each camera's centre
    resolution (its focal length in pixels per radian at the principal point) and principal point."""
    from .fitting import centre_resolution

    warns: List[str] = []
    for part in parts:
        idx = np.array(part.index, dtype=int)
        C = cov1[np.ix_(idx, idx)] * noise ** 2
        g = _centre_gradient(part)
        fc = np.array(centre_resolution(part.camera))
        rel = float(np.max(np.sqrt(np.maximum(np.einsum("ij,jk,ik->i", g, C, g), 0.0)) / fc))
        who = f" of {part.prefix.rstrip('.')}" if part.prefix else ""
        findings = [(rel, f"the focal length{who} is uncertain by {100 * rel:.2g} % (at {noise:.2g} px noise): the "
                     "boards barely constrain it; tilt the board by 30-60 degrees in several views")]
        for axis, side in (("cx", part.camera.width), ("cy", part.camera.height)):
            if axis in part.free:
                s = math.sqrt(max(float(C[part.free.index(axis), part.free.index(axis)]), 0.0))
                findings.append((s / side, f"the principal point {part.prefix}{axis} is uncertain by {s:.3g} px "
                                 f"({100 * s / side:.2g} % of the image side): add views with the board tilted "
                                 "about both axes and spread over the image"))
        for r, what in findings:
            if r > 0.05:
                return warns, what.replace("is uncertain", "is not observable: uncertain")
            if r > 0.01:
                warns.append(what)
    return warns, None


def analyse(pb: Problem, state: State, loss: Loss, names: List[str], parts: Sequence[CameraPart]) -> Analysis:
    """Covariance and observability of the global parameters named ``names`` (camera-qualified in a
    rig, e.g. ``cam1.fx``), see the module docstring.

    A direction the normal matrix cannot see is *redundant* when the intrinsics alone (poses held) do
    not see it either -- the projection does not change along it, as for (fx, xi, alpha) of a Double
    Sphere at xi = 0 -- and harmless; it is left out of the covariance.  One that only the poses
    compensate (focal length against board distance) is what makes a calibration unobservable."""
    S0, ev = covariance_unscaled(pb, state, loss)
    act = active_mask(pb)
    e = np.linalg.norm(ev.r, axis=-1)
    w = loss.weight(e) * act
    dof = max(1, 2 * int(act.sum()) - pb.n_global - (0 if pb.poses_fixed else 6 * pb.n_frames))
    sigma = math.sqrt(float(np.sum(w * e * e)) / dof)
    if not names:
        return Analysis([], np.zeros((0, 0)), {}, sigma)
    U = normal_equations(ev, w, pb.n_frames).U
    d = np.sqrt(np.maximum(np.diag(U), 1e-300))
    Us = U / np.outer(d, d)
    lam, vec = np.linalg.eigh(S0 / np.outer(d, d))
    top = max(float(lam[-1]), 1e-300)
    keep = lam > _SINGULAR * top
    warns: List[str] = []
    for j in np.flatnonzero(~keep):
        v = vec[:, j]
        if float(v @ Us @ v) < 1e-8 * float(np.linalg.eigvalsh(Us)[-1]):
            continue  # redundant: the projection itself does not change along v
        msg, fatal = _null_message(names, v, pb.n_frames)
        if fatal:
            return Analysis(names, np.full((len(names), len(names)), np.nan), {n: math.inf for n in names}, sigma,
                            [], msg)
        warns.append(msg)
    cov1 = (vec[:, keep] / lam[keep]) @ vec[:, keep].T / np.outer(d, d)
    std1 = np.sqrt(np.maximum(np.diag(cov1), 0.0))
    more, error = _std_findings(parts, cov1, max(sigma, 0.1))
    return Analysis(names, cov1 * sigma ** 2, {n: float(s * sigma) for n, s in zip(names, std1)}, sigma,
                    warns + more, error)


def raise_if_fatal(analysis: Analysis) -> None:
    if analysis.error is not None:
        raise EstimationError(analysis.error)


def format_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    """A plain text table, columns padded (right-aligned but for the first)."""
    cols = list(zip(*([list(header)] + [list(r) for r in rows])))
    widths = [max(len(c) for c in col) for col in cols]
    lines = []
    for r in [list(header)] + [list(x) for x in rows]:
        cells = [r[0].ljust(widths[0])] + [c.rjust(w) for c, w in zip(r[1:], widths[1:])]
        lines.append("  ".join(cells).rstrip())
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def number(v: float, std: Optional[float] = None) -> str:
    """A parameter value (and its std) with as many digits as the value's size calls for."""
    txt = f"{v:.6g}" if abs(v) < 1e-3 and v != 0 else f"{v:.6f}".rstrip("0").rstrip(".") if abs(v) < 10 else f"{v:.3f}"
    if std is None:
        return txt
    return f"{txt} +- {std:.2g}"
