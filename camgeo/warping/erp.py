"""DAC's image <-> ERP-patch conversion, expressed as warps between cameras.

An ERP patch is an :class:`~camgeo.Equirectangular` camera (a window of the
gravity-aligned sphere).  Converting an image to a patch is one warp:

    warp(image, src=camera_aug, dst=patch, R=R_erp_from_cam_aug)

* **Pitch / roll** (pitch-aware conversion): ``R_erp_from_cam = R_x(pitch) @
  R_z(roll)``; a camera pitched up by ``p`` looks at latitude ``-p``, so the
  patch is normally centred there (:func:`patch_for_camera`).  A ``yaw`` turns
  the camera about gravity first (``R_y(yaw) @ R_x(pitch) @ R_z(roll)``, a patch
  centred at longitude ``yaw``); ``R_erp_from_cam`` may also be given whole.
* **Tangent-plane augmentation** (DAC paper eq. 4 / ``cam_to_erp_patch_fast``):
  the gnomonic tangent coordinates ``t = (x, y)`` of a patch pixel are mapped to
  ``t' = scale * R2(rotation_2d) t + translation`` before the source camera's
  intrinsics are applied.  For any camera model this is the composition of

  - a rotation about the optical axis, ``R_z(rotation_2d)``, applied to the
    camera-frame ray (exactly the 2-D rotation of the tangent plane), and
  - a change of the source camera's intrinsics: focal lengths ``fx, fy``
    multiplied by ``scale`` and the principal point moved by
    ``(fx * tx, fy * ty)``, i.e. the image resized by ``1 / scale`` about the
    principal point and shifted.  No camera type is special-cased.

* **Depth rule.**  With ``scale = s`` the content appears ``1 / s`` times its
  true size in the patch, as if every object were ``s`` times farther away, so
  range in the patch is ``s * range`` (in terms of the magnification
  ``m = 1 / s``: ``range / m``).  This is DAC's ``depth *= scale_fac`` (which
  the reference code applies to every camera although it only rescales
  pinhole images); here image and depth always agree.  Rotation and
  translation leave range unchanged.
* **FoV alignment** (paper sec. 4.2): :func:`fov_alignment_scale` returns DAC's
  ``scale_fac = FoV_camera / FoV_patch`` on the vertical axis (the official
  loaders use ``hFOV``, the vertical field of view, against
  ``patch_h / erp_h * pi``, times a margin of 1.2).

The inverse (:func:`erp_to_image`, :func:`erp_depth_to_image`) is the same warp
with the cameras swapped: exact per-pixel inverse maps (``atan2`` everywhere,
rays beyond 90 degrees, any pitch), no lookup tables.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping, NamedTuple, Optional, Sequence, Tuple, cast

import numpy as np

from ..cameras.base import CameraModel, Cameras
from ..cameras.equirectangular import Equirectangular, Patches
from ..rotation import rotation_from_pitch_roll
from ._erpgeometry import (
    _finite,
    _geometry,
    _translation,
    augmented_camera,
    erp_from_camera_rotation,
    range_to_z_batch,
    z_to_range_items,
)
from .core import _check_camera, warp, warp_depth
from .view import ErpView, as_view

__all__ = [
    "patch_for_camera",
    "patch_window",
    "PatchWindow",
    "image_to_erp",
    "depth_to_erp",
    "erp_to_image",
    "erp_depth_to_image",
    "fov_alignment_scale",
    "TangentAugmentation",
    "augmented_camera",
    "erp_from_camera_rotation",
]


def _check_patch(patch: Any) -> Any:
    for i, p in enumerate(patch if isinstance(patch, (list, tuple)) else [patch]):
        if not isinstance(p, Equirectangular):
            where = f"patch[{i}]" if isinstance(patch, (list, tuple)) else "patch"
            raise TypeError(f"{where} must be a camgeo.Equirectangular camera, got {type(p).__name__}")
    return patch


@dataclass(frozen=True)
class TangentAugmentation:
    """Tangent-plane augmentation of DAC eq. 4: ``t' = scale * R2(rotation) t + translation``.

    Attributes:
        scale: DAC's ``scale_fac`` (> 1 shrinks the content, range x scale).
        rotation: in-plane rotation (radians).
        translation: ``(tx, ty)`` in normalised image units of the source camera.
    """

    scale: float = 1.0
    rotation: float = 0.0
    translation: Tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        s = _finite(self.scale, "scale")
        if s <= 0:
            raise ValueError(f"scale must be > 0, got {self.scale!r}")
        _finite(self.rotation, "rotation")
        object.__setattr__(self, "translation", _translation(self.translation))

    @classmethod
    def sample(cls, rng: np.random.Generator, ranges: Mapping[str, Any]) -> TangentAugmentation:
        """Draw an augmentation uniformly from ``ranges``.

        Args:
            rng: a NumPy ``Generator``.
            ranges: optional keys ``"scale"`` ``(lo, hi)``, ``"rotation"``
                ``(lo, hi)`` radians, ``"translation"`` ``(lo, hi)`` (both axes)
                or ``((xlo, xhi), (ylo, yhi))``.  Missing keys mean no augmentation.
        """
        if not isinstance(rng, np.random.Generator):
            raise TypeError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
        unknown = set(ranges) - {"scale", "rotation", "translation"}
        if unknown:
            raise ValueError(f"ranges has unknown key(s) {sorted(unknown)}")

        def draw(key: str, lo_hi: Any) -> float:
            lo, hi = (float(v) for v in lo_hi)
            if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                raise ValueError(f"ranges[{key!r}] must be (lo, hi) with lo <= hi, got {lo_hi!r}")
            return float(rng.uniform(lo, hi))

        scale = draw("scale", ranges["scale"]) if "scale" in ranges else 1.0
        rot = draw("rotation", ranges["rotation"]) if "rotation" in ranges else 0.0
        tx = ty = 0.0
        if "translation" in ranges:
            t = ranges["translation"]
            if np.ndim(t) == 2:
                tx, ty = draw("translation", t[0]), draw("translation", t[1])
            else:
                tx, ty = draw("translation", t), draw("translation", t)
        return cls(scale=scale, rotation=rot, translation=(tx, ty))

    def as_kwargs(self) -> dict:
        """Keyword arguments for :func:`image_to_erp` / :func:`depth_to_erp`."""
        return {"scale": self.scale, "rotation_2d": self.rotation, "translation": self.translation}

    def to_view(self, view: Optional[ErpView] = None) -> ErpView:
        """``view`` (default: a level camera) with this tangent-plane augmentation: the value the
        conversions take as ``view=``."""
        if view is None:
            return ErpView.from_angles(scale=self.scale, rotation_2d=self.rotation, translation=self.translation)
        if not isinstance(view, ErpView):
            raise TypeError(f"view must be a camgeo.ErpView, got {type(view).__name__}")
        return view.replace(scale=self.scale, rotation_2d=self.rotation, translation=self.translation)


# ------------------------------------------------------------ patch choice
def _camera_extent_rays(camera: CameraModel, samples: int = 181) -> np.ndarray:
    """Unit rays of the image border plus a coarse interior grid (valid ones only)."""
    w, h = camera.width, camera.height
    us = np.linspace(-0.5, w - 0.5, samples)
    vs = np.linspace(-0.5, h - 0.5, samples)
    border = np.concatenate([
        np.stack([us, np.full_like(us, -0.5)], -1),
        np.stack([us, np.full_like(us, h - 0.5)], -1),
        np.stack([np.full_like(vs, -0.5), vs], -1),
        np.stack([np.full_like(vs, w - 0.5), vs], -1),
    ])
    gu, gv = np.meshgrid(np.linspace(-0.5, w - 0.5, 61), np.linspace(-0.5, h - 0.5, 61))
    pts = np.concatenate([border, np.stack([gu, gv], -1).reshape(-1, 2)])
    rays, ok = camera.unproject(pts)
    return rays[ok]


class PatchWindow(NamedTuple):
    """The part of the sphere a camera's image covers, as :func:`patch_for_camera` frames it:
    centred at longitude 0 and latitude ``lat`` (radians), ``half_lat`` / ``half_lon`` either side.
    :meth:`patch` gives the ERP patch of that window for any full-ERP height."""

    lat: float
    half_lat: float
    half_lon: float

    def patch(self, erp_height: int) -> Equirectangular:
        """The :class:`~camgeo.Equirectangular` patch of this window in a full ERP of ``erp_height`` rows."""
        if isinstance(erp_height, bool) or not isinstance(erp_height, (int, np.integer)) or erp_height <= 0:
            raise ValueError(f"erp_height must be a positive integer, got {erp_height!r}")
        erp_height = int(erp_height)
        f = erp_height / math.pi
        h = max(1, int(math.ceil(2 * self.half_lat * f - 1e-9)))
        w = max(1, min(2 * erp_height, int(math.ceil(2 * self.half_lon * f - 1e-9))))
        return Equirectangular.patch(erp_height, h, w, lat=self.lat, lon=0.0)


def _pitch_roll(pitch: Any, roll: Any, view: Optional[ErpView]) -> Tuple[float, float]:
    """The camera's pitch and roll from the keywords or a view (one without yaw, not a batch)."""
    if view is None:
        return _finite(pitch, "pitch"), _finite(roll, "roll")
    v = as_view(view, pitch=pitch, roll=roll)
    if v.batch_shape:
        raise ValueError("patch_for_camera takes one view, not a batch")
    yaw, p, r = v._angles()
    if abs(yaw) > 1e-12:
        raise ValueError(f"the view has a yaw ({yaw:.6g} rad); patch_for_camera centres patches at longitude 0")
    return p, r


def patch_window(camera: CameraModel, pitch: float = 0.0, roll: float = 0.0, *,
                 view: Optional[ErpView] = None) -> PatchWindow:
    """The :class:`PatchWindow` of :func:`patch_for_camera`: the camera's extent is unprojected once,
    and the window serves every ERP height (a model's canonical and forward patches, say)."""
    _check_camera(camera, "camera")
    p, r = _pitch_roll(pitch, roll, view)
    lat0 = -p
    if abs(lat0) > math.pi / 2:
        raise ValueError(f"pitch must lie in [-pi/2, pi/2], got {p!r}")
    R_erp = rotation_from_pitch_roll(p, r)
    rays = _camera_extent_rays(camera) @ R_erp.T
    if rays.shape[0] == 0:
        raise ValueError("camera has no valid pixel to cover")
    lon = np.arctan2(rays[:, 0], rays[:, 2])
    lat = np.arctan2(rays[:, 1], np.hypot(rays[:, 0], rays[:, 2]))
    # does the image see the north (up, -y) or south (down, +y) pole?
    poles = []
    for s in (-1.0, 1.0):
        uv, ok = camera.project(R_erp.T @ np.array([0.0, s, 0.0]))
        poles.append(bool(ok) and bool(camera.contains(uv)))
    north, south = poles
    half_lon = math.pi if (north or south) else float(np.abs(lon).max())
    half_lat = float(np.abs(lat - lat0).max())
    lat_c = lat0
    if north or south or lat0 - half_lat < -math.pi / 2 or lat0 + half_lat > math.pi / 2:
        lo = -math.pi / 2 if north else max(float(lat.min()), -math.pi / 2)
        hi = math.pi / 2 if south else min(float(lat.max()), math.pi / 2)
        lat_c = 0.5 * (lo + hi)
        half_lat = 0.5 * (hi - lo)
    return PatchWindow(lat_c, half_lat, half_lon)


def patch_for_camera(
    camera: CameraModel,
    erp_height: int = 1400,
    pitch: float = 0.0,
    roll: float = 0.0,
    size: Optional[Tuple[int, int]] = None,
    *,
    view: Optional[ErpView] = None,
) -> Equirectangular:
    """An ERP patch (of the full ERP of height ``erp_height``) covering the camera's FoV.

    The patch is centred at longitude 0 and latitude ``-pitch`` (the camera's
    optical axis) and made just large enough, symmetrically, to contain every
    valid ray of the image.  When that symmetric window would cross a pole, the
    window is instead the latitude range actually covered, clipped to the poles;
    a camera that sees a pole gets the full 360 degrees of longitude.
    (:func:`patch_window` gives that window for several ERP heights at once.)

    Args:
        camera: the source camera.
        erp_height: height of the full ERP (DAC's canonical 1400).
        pitch: upward pitch of the camera (radians).
        roll: roll of the camera (radians).
        size: ``(height, width)`` of the patch; the FoV is then not used and the
            patch is centred at latitude ``-pitch``.
        view: the camera's pose as an :class:`~camgeo.ErpView` instead of ``pitch`` / ``roll``
            (its pitch and roll are used; a view with a yaw is refused, since patches here are
            centred at longitude 0, and its tangent-plane augmentation does not change the patch).

    Returns:
        An :class:`~camgeo.Equirectangular` patch.
    """
    if isinstance(erp_height, bool) or not isinstance(erp_height, (int, np.integer)) or erp_height <= 0:
        raise ValueError(f"erp_height must be a positive integer, got {erp_height!r}")
    if size is None:
        return patch_window(camera, pitch, roll, view=view).patch(int(erp_height))
    _check_camera(camera, "camera")
    p, _ = _pitch_roll(pitch, roll, view)
    lat0 = -p
    if abs(lat0) > math.pi / 2:
        raise ValueError(f"pitch must lie in [-pi/2, pi/2], got {p!r}")
    try:
        h, w = (int(v) for v in size)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"size must be (height, width), got {size!r}") from exc
    if h <= 0 or w <= 0:
        raise ValueError(f"size must be positive, got {size!r}")
    return Equirectangular.patch(int(erp_height), h, w, lat=lat0, lon=0.0)


def fov_alignment_scale(
    camera: CameraModel, patch: Equirectangular, axis: str = "vertical", margin: float = 1.0
) -> float:
    """DAC's FoV-alignment factor ``s = FoV_camera / FoV_patch * margin``.

    The official loaders use the vertical field of view (``hFOV``, e.g.
    ``2 atan(H / 2 fy)`` for a pinhole) against the patch's vertical extent
    ``patch_h / erp_h * pi``, with ``margin = 1.2``.  Passing the result as
    ``scale`` to :func:`image_to_erp` / :func:`depth_to_erp` makes the camera's
    FoV fill about ``1 / margin`` of the patch height.  Like DAC, the factor
    compares angles but acts on tangent coordinates, so the aligned vertical
    extent is ``atan(tan(a_top) / s) + atan(tan(a_bottom) / s)``, equal to
    ``FoV / s`` only to first order (NYU into a 500-row patch at 1400: 479 rows).

    Args:
        camera: the source camera (its :meth:`~camgeo.CameraModel.fov`).
        patch: the ERP patch.
        axis: ``"vertical"`` (DAC), ``"horizontal"`` or ``"max"`` (the larger ratio).
        margin: extra factor (DAC training: 1.2).

    Returns:
        The scale factor (DAC's ``scale_fac``).
    """
    _check_camera(camera, "camera")
    _check_patch(patch)
    m = _finite(margin, "margin")
    if m <= 0:
        raise ValueError(f"margin must be > 0, got {margin!r}")
    fov = camera.fov()
    pv = patch.height / patch.fy
    ph = patch.width / patch.fx
    if axis == "vertical":
        s = fov.vertical / pv
    elif axis == "horizontal":
        s = fov.horizontal / ph
    elif axis == "max":
        s = max(fov.vertical / pv, fov.horizontal / ph)
    else:
        raise ValueError(f"axis must be 'vertical', 'horizontal' or 'max', got {axis!r}")
    if not s > 0:
        raise ValueError("camera has an empty field of view")
    return float(s * m)


# ----------------------------------------------------------- conversions
def image_to_erp(
    image: Any,
    camera: Cameras,
    patch: Patches,
    pitch: float = 0.0,
    roll: float = 0.0,
    scale: float = 1.0,
    rotation_2d: float = 0.0,
    translation: Sequence[float] = (0.0, 0.0),
    interpolation: str = "bilinear",
    mask: Any = None,
    border: Any = 0,
    *,
    yaw: float = 0.0,
    R_erp_from_cam: Any = None,
    view: Optional[ErpView] = None,
) -> Tuple[Any, Any]:
    """Resample an image into an ERP patch (DAC's pitch-aware conversion).

    Args:
        image: NumPy HW/HWC or Torch CHW/NCHW image of ``camera``.
        camera: the image's camera (any model).
        patch: the target ERP patch (e.g. from :func:`patch_for_camera`).
        pitch: upward pitch of the camera (radians).
        roll: camera roll (radians), ``R_erp_from_cam = R_x(pitch) R_z(roll)``.
        scale: tangent-plane scale (DAC ``scale_fac``; > 1 shrinks the content).
        rotation_2d: tangent-plane rotation (radians, DAC's roll sign).
        translation: tangent-plane translation ``(tx, ty)`` (normalised units).
        interpolation: ``"bilinear"`` or ``"nearest"``.
        mask: optional boolean ``(H, W)`` mask of usable image pixels.
        border: value of invalid patch pixels.
        yaw: heading of the camera about gravity (radians): ``R_erp_from_cam =
            R_y(yaw) R_x(pitch) R_z(roll)``; the optical axis lands at longitude ``yaw``.
        R_erp_from_cam: the full camera rotation instead of ``pitch`` / ``roll`` / ``yaw``
            (the tangent-plane ``rotation_2d`` still applies on top).
        view: the whole pose as one :class:`~camgeo.ErpView` (validated when it was made),
            instead of the pose keywords above (``pitch`` ... ``R_erp_from_cam``); giving both
            is an error.  The keywords build the same view: results are bit-identical.

    Returns:
        ``(erp, valid)``: the patch image and its boolean validity mask.  NaN / inf pixels of a
        float image are holes: patch pixels they reach are invalid and hold ``border`` (as
        :func:`camgeo.warp`), so ``erp[valid]`` is finite.

    Batches: ``camera`` and ``patch`` may be camera batches or lists (any models and sizes),
    ``pitch``, ``roll``, ``yaw``, ``scale``, ``rotation_2d`` ``(B,)`` arrays, ``translation``
    ``(B, 2)``, ``R_erp_from_cam`` ``(B, 3, 3)``; images and masks as for :func:`camgeo.warp`.
    The same holds for :func:`depth_to_erp`, :func:`erp_to_image` and :func:`erp_depth_to_image`
    (``docs/geometry/batched.md``).  Pose values are read as numbers (not differentiable).
    """
    _check_patch(patch)
    g = _geometry(camera, as_view(view, pitch=pitch, roll=roll, yaw=yaw, scale=scale, rotation_2d=rotation_2d,
                                  translation=translation, R_erp_from_cam=R_erp_from_cam), patch)
    return warp(image, g.cam, patch, R=g.R, interpolation=interpolation, src_mask=g.mask(mask, g.cam),
                border=border)


def depth_to_erp(
    depth: Any,
    camera: Cameras,
    patch: Patches,
    pitch: float = 0.0,
    roll: float = 0.0,
    scale: float = 1.0,
    rotation_2d: float = 0.0,
    translation: Sequence[float] = (0.0, 0.0),
    *,
    kind: str,
    mode: str = "nearest",
    mask: Any = None,
    yaw: float = 0.0,
    R_erp_from_cam: Any = None,
    view: Optional[ErpView] = None,
) -> Tuple[Any, Any]:
    """Resample a depth map into an ERP patch as **range**, with DAC's scale rule.

    The output is ``scale * range`` (see the module notes): the depth the patch
    content appears to have.  Valid depth is never mixed with invalid pixels.

    Args:
        depth: ``(..., H, W)`` depth of ``camera`` (NumPy or Torch float).
        camera: the depth map's camera.
        patch: the target ERP patch.
        pitch: as in :func:`image_to_erp`.
        roll: as in :func:`image_to_erp`.
        scale: as in :func:`image_to_erp`.
        rotation_2d: as in :func:`image_to_erp`.
        translation: as in :func:`image_to_erp`.
        kind: what ``depth`` holds, ``"z"`` or ``"range"`` (required: the two
            differ off-axis).
        mode: ``"nearest"`` or ``"valid_bilinear"``.
        mask: optional boolean ``(H, W)`` mask of usable pixels.
        yaw: as in :func:`image_to_erp`.
        R_erp_from_cam: as in :func:`image_to_erp`.
        view: as in :func:`image_to_erp`.

    Returns:
        ``(range_erp, valid)``.
    """
    _check_patch(patch)
    g = _geometry(camera, as_view(view, pitch=pitch, roll=roll, yaw=yaw, scale=scale, rotation_2d=rotation_2d,
                                  translation=translation, R_erp_from_cam=R_erp_from_cam), patch)
    if kind == "z":
        # the z-buffer belongs to the real camera (z = range * ray_z of its pixels)
        from ..depth import z_to_range

        if g.n is None:  # one camera, checked by _geometry
            depth = z_to_range(depth, cast(CameraModel, camera))[0]
        else:
            depth = z_to_range_items(depth, camera, g.n)
        kind = "range"
    out, valid = warp_depth(depth, g.cam, patch, R=g.R, kind=kind, out_kind="range", mode=mode,
                            src_mask=g.mask(mask, g.cam))
    return g.scaled(out), valid


def erp_to_image(
    erp: Any,
    patch: Patches,
    camera: Cameras,
    pitch: float = 0.0,
    roll: float = 0.0,
    scale: float = 1.0,
    rotation_2d: float = 0.0,
    translation: Sequence[float] = (0.0, 0.0),
    interpolation: str = "bilinear",
    mask: Any = None,
    border: Any = 0,
    *,
    yaw: float = 0.0,
    R_erp_from_cam: Any = None,
    view: Optional[ErpView] = None,
) -> Tuple[Any, Any]:
    """Map an ERP patch back into the camera image (the exact inverse of :func:`image_to_erp`).

    Args:
        erp: NumPy HW/HWC or Torch CHW/NCHW patch image.
        patch: the ERP patch camera of ``erp``.
        camera: the output camera.
        pitch: the value used for :func:`image_to_erp`.
        roll: the value used for :func:`image_to_erp`.
        scale: the value used for :func:`image_to_erp`.
        rotation_2d: the value used for :func:`image_to_erp`.
        translation: the value used for :func:`image_to_erp`.
        interpolation: ``"bilinear"`` or ``"nearest"``.
        mask: optional boolean mask of usable patch pixels (e.g. its ``valid``).
        border: value of invalid output pixels.
        yaw: the value used for :func:`image_to_erp`.
        R_erp_from_cam: the value used for :func:`image_to_erp`.
        view: the value used for :func:`image_to_erp` (one :class:`~camgeo.ErpView` for the round trip).

    Returns:
        ``(image, valid)``; NaN / inf patch pixels are holes, as in :func:`image_to_erp`.
    """
    _check_patch(patch)
    g = _geometry(camera, as_view(view, pitch=pitch, roll=roll, yaw=yaw, scale=scale, rotation_2d=rotation_2d,
                                  translation=translation, R_erp_from_cam=R_erp_from_cam), patch)
    return warp(erp, patch, g.cam, R=np.swapaxes(g.R, -1, -2), interpolation=interpolation,
                src_mask=g.mask(mask, patch), border=border)


def erp_depth_to_image(
    erp_depth: Any,
    patch: Patches,
    camera: Cameras,
    pitch: float = 0.0,
    roll: float = 0.0,
    scale: float = 1.0,
    rotation_2d: float = 0.0,
    translation: Sequence[float] = (0.0, 0.0),
    out_kind: str = "range",
    mode: str = "nearest",
    mask: Any = None,
    *,
    yaw: float = 0.0,
    R_erp_from_cam: Any = None,
    view: Optional[ErpView] = None,
) -> Tuple[Any, Any]:
    """Map ERP range (e.g. a prediction) back into the camera image.

    Undoes :func:`depth_to_erp`: the range is divided by ``scale`` and, for
    ``out_kind="z"``, converted to the camera's z-buffer.

    Args:
        erp_depth: ``(..., h, w)`` range in the patch.
        patch: the ERP patch camera.
        camera: the output camera.
        pitch: as for :func:`depth_to_erp`.
        roll: as for :func:`depth_to_erp`.
        scale: as for :func:`depth_to_erp`.
        rotation_2d: as for :func:`depth_to_erp`.
        translation: as for :func:`depth_to_erp`.
        out_kind: ``"range"`` or ``"z"``.
        mode: ``"nearest"`` or ``"valid_bilinear"``.
        mask: optional boolean mask of usable patch pixels.
        yaw: as for :func:`depth_to_erp`.
        R_erp_from_cam: as for :func:`depth_to_erp`.
        view: as for :func:`depth_to_erp`.

    Returns:
        ``(depth, valid)`` of the camera's size.
    """
    _check_patch(patch)
    if out_kind not in ("range", "z"):
        raise ValueError(f"out_kind must be 'range' or 'z', got {out_kind!r}")
    g = _geometry(camera, as_view(view, pitch=pitch, roll=roll, yaw=yaw, scale=scale, rotation_2d=rotation_2d,
                                  translation=translation, R_erp_from_cam=R_erp_from_cam), patch)
    out, valid = warp_depth(erp_depth, patch, g.cam, R=np.swapaxes(g.R, -1, -2), kind="range", out_kind="range",
                            mode=mode, src_mask=g.mask(mask, patch))
    out = g.scaled(out, divide=True)
    if out_kind == "z":
        from ..depth import range_to_z

        if g.n is not None:
            return range_to_z_batch(out, valid, camera, g.n)
        out, ok = range_to_z(out, cast(CameraModel, camera))  # one camera, checked by _geometry
        valid = valid & ok
    return out, valid
