"""Synthetic photos of calibration boards through any camgeo camera, with the true corner pixels.

:func:`render_board` ray-traces the board plane for every pixel of a camera of any model (fisheyes
beyond 180 degrees included): each pixel's unit ray (``camera.unproject``) is intersected with the board
plane and the board's pattern is read there (the exact pattern of :meth:`camgeo.Board.draw`, evaluated
in metres, no texture resampling).  Pixels whose centre sample and neighbours disagree (edges) are
averaged over ``supersample x supersample`` rays spread over the pixel (a box filter: the antialiasing
of an ideal sensor).  :func:`board_pose` and :func:`random_board_pose` place a board at a chosen angle
from the optical axis, facing the camera.

Pose convention: ``R``, ``t`` map board points to the camera frame, ``X_cam = R @ X_board + t``.
The camera sees the board's front when its centre lies on the board's ``z < 0`` side (``z`` points
into the board); rays that miss the board's sheet, or a board seen from the back, see the background.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any, Optional, Tuple, Union

import numpy as np

from . import _board_layout as lay

if TYPE_CHECKING:
    from ..cameras.base import CameraModel
    from .board import Board, Detection

__all__ = ["render_board", "board_pose", "random_board_pose"]

Pose = Tuple[np.ndarray, np.ndarray]


def _check_camera(camera: Any) -> CameraModel:
    from ..cameras.base import CameraModel

    if not isinstance(camera, CameraModel) or camera.batch_shape:
        raise TypeError(f"camera must be a scalar camgeo camera, got {type(camera).__name__}")
    return camera


def _check_pose(R: Any, t: Any) -> Pose:
    from ..rotation import check_rotation

    Rm = check_rotation(R, "R")
    try:
        tv = np.asarray(t, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise TypeError(f"t must be a 3-vector of metres, got {type(t).__name__}") from None
    if tv.shape != (3,) or not np.isfinite(tv).all():
        raise ValueError(f"t must be a finite 3-vector (metres), got {np.asarray(t).tolist()!r}")
    return Rm, tv


def _background(background: Any, shape: Tuple[int, int]) -> np.ndarray:
    bg = np.asarray(background, dtype=np.float64)
    if bg.ndim == 0:
        return np.full(shape, float(bg))
    if bg.ndim == 3 and bg.shape[2] == 1:
        bg = bg[..., 0]
    if bg.shape != shape:
        raise ValueError(f"background must be a grey level or a grey image of shape {shape}, got shape {bg.shape}")
    if not np.isfinite(bg).all():
        raise ValueError("background must be finite")
    return bg


def _shade(board: Board, camera: CameraModel, R: np.ndarray, t: np.ndarray, uv: np.ndarray, bg: np.ndarray,
           levels: Tuple[float, float, float], margin: float) -> np.ndarray:
    """Grey value seen along the rays of pixels ``uv`` (N, 2); ``bg`` the background at those pixels."""
    black, white, outside = levels
    rays, valid = camera.unproject(uv)
    c = -(R.T @ t)  # camera centre in the board frame
    out = np.where(valid, bg, outside)
    if c[2] >= 0:  # the camera is behind the board (or in its plane): the front is never seen
        return out
    dz = rays @ R[:, 2]  # the rays' components along the board normal (R^T d)_z
    hit = np.flatnonzero(valid & (dz > 1e-12))
    d = rays[hit]
    lam = -c[2] / dz[hit]
    x = c[0] + lam * (d @ R[:, 0])
    y = c[1] + lam * (d @ R[:, 1])
    x0, y0, x1, y1 = lay.extent(board.kind, board.params)
    pad = margin * lay.unit(board.kind, board.params)
    on = (x >= x0 - pad) & (x <= x1 + pad) & (y >= y0 - pad) & (y <= y1 + pad)
    if on.any():
        refl = lay.paint(board.kind, board.params, x[on], y[on])
        out[hit[on]] = black + (white - black) * refl
    return out


def _lattice(n: int) -> np.ndarray:
    """``n`` sample offsets in the pixel ``[-0.5, 0.5)^2``: a rank-1 (Fibonacci-like) lattice, whose ``n``
    distinct columns and rows resolve an edge of any direction to about ``1 / n`` of a pixel (a square
    grid of ``n`` samples resolves edges along the axes only to ``1 / sqrt(n)``)."""
    a = max(1, int(round(n / 1.618033988749895)))
    while math.gcd(a, n) != 1:
        a += 1
    k = np.arange(n)
    return np.stack([(k + 0.5) / n, ((k * a) % n + 0.5) / n], axis=-1) - 0.5


def _edges(img: np.ndarray) -> np.ndarray:
    """Pixels whose centre value differs from one of their 8 neighbours': every pixel that a straight edge
    crosses is one of them (the edge passes within 0.71 px of its centre, so a neighbour lies beyond it)."""
    p = np.pad(img, 1, mode="edge")
    h, w = img.shape
    diff = np.zeros((h, w), bool)
    for dv in (-1, 0, 1):
        for du in (-1, 0, 1):
            if dv or du:
                diff |= p[1 + dv:1 + dv + h, 1 + du:1 + du + w] != img
    return diff


def render_board(board: Board, camera: CameraModel, R: Any, t: Any, *, background: Any = 128.0,
                 blur_px: float = 0.0, noise: float = 0.0, supersample: int = 32, margin: float = 0.5,
                 black: float = 25.0, white: float = 230.0, outside: float = 0.0,
                 rng: Union[None, int, np.random.Generator] = None) -> Tuple[np.ndarray, Detection]:
    """A grey photo of ``board`` taken by ``camera`` and the true pixels of its visible corners.

    Args:
        board: the board (:class:`camgeo.Board`).
        camera: any scalar camgeo camera; the image has its size.
        R: the board's orientation, ``X_cam = R @ X_board + t`` (3x3 rotation).
        t: the board's origin in the camera frame (metres).
        background: grey level (0-255) of rays that miss the sheet, or a grey ``(H, W)`` image.
        blur_px: standard deviation of a Gaussian blur, pixels (0: none).
        noise: standard deviation of additive Gaussian noise, grey levels.
        supersample: rays per pixel at edges (1: one ray through each pixel centre), spread over the
            pixel on a rank-1 lattice.
        margin: the white paper around the pattern, in squares (tags).
        black: grey level of the ink.
        white: grey level of the paper.
        outside: grey level of pixels without a valid ray (outside a fisheye's image circle).
        rng: seed or generator of the noise.

    Returns:
        ``(image, truth)``: ``(H, W)`` uint8 and a :class:`camgeo.Detection` of every corner that projects
        validly inside the image (camgeo's pixel convention) when the front faces the camera.
    """
    from .board import Board, Detection

    if not isinstance(board, Board):
        raise TypeError(f"board must be a camgeo.Board, got {type(board).__name__}")
    camera = _check_camera(camera)
    Rm, tv = _check_pose(R, t)
    s = lay.check_count("supersample", supersample, 1)
    for name, v in (("blur_px", blur_px), ("noise", noise), ("margin", margin)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ValueError(f"{name} must be a non-negative number, got {v!r}")
    h, w = camera.height, camera.width
    bg = _background(background, (h, w))
    levels = (float(black), float(white), float(outside))
    grid = camera.pixel_grid().reshape(-1, 2)
    img = _shade(board, camera, Rm, tv, grid, bg.reshape(-1), levels, margin).reshape(h, w)
    if s > 1:
        edge = np.flatnonzero(_edges(img))
        if edge.size:
            sub = grid[edge][:, None, :] + _lattice(s)[None]
            vals = _shade(board, camera, Rm, tv, sub.reshape(-1, 2), np.repeat(bg.reshape(-1)[edge], s),
                          levels, margin)
            img.reshape(-1)[edge] = vals.reshape(-1, s).mean(axis=1)
    img = _degrade(img, blur_px, noise, rng)
    return img, _truth(board, camera, Rm, tv, Detection)


def _degrade(img: np.ndarray, blur_px: float, noise: float, rng: Union[None, int, np.random.Generator]) -> np.ndarray:
    if blur_px > 0:
        import cv2

        img = cv2.GaussianBlur(img, (0, 0), sigmaX=float(blur_px), sigmaY=float(blur_px),
                               borderType=cv2.BORDER_REPLICATE)
    if noise > 0:
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        img = img + gen.normal(0.0, float(noise), img.shape)
    return np.clip(np.round(img), 0, 255).astype(np.uint8)


def _truth(board: Board, camera: CameraModel, R: np.ndarray, t: np.ndarray, cls: Any) -> Detection:
    size = (camera.width, camera.height)
    if (R.T @ t)[2] <= 0:  # camera centre -R^T t on the back side (z >= 0)
        return cls.empty(size)  # type: ignore[no-any-return]
    uv, valid = camera.project(board.points @ R.T + t)
    keep = valid & camera.contains(uv)
    ids = np.flatnonzero(keep)
    return cls(ids, uv[keep], board.points[keep], size)  # type: ignore[no-any-return]


# ------------------------------------------------------------------------ poses
def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    a = axis / np.linalg.norm(axis)
    K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1.0 - math.cos(angle)) * (K @ K)  # type: ignore[no-any-return]


def board_pose(board: Board, off_axis_deg: float, distance: float, *, azimuth_deg: float = 0.0,
               tilt_deg: float = 0.0, tilt_azimuth_deg: float = 0.0, roll_deg: float = 0.0) -> Pose:
    """The pose ``(R, t)`` (board -> camera) of a board whose centre lies ``off_axis_deg`` from the optical
    axis, in the direction ``azimuth_deg`` around it (0: towards +x, 90: towards +y, down), ``distance``
    metres from the camera centre.

    The board faces the camera (its normal along the ray to its centre; at 0 degrees off-axis it is upright
    and fronto-parallel, ``R = I``), then turns by ``roll_deg`` about its normal and tilts by ``tilt_deg``
    about the in-plane axis at ``tilt_azimuth_deg``.  Tilts below 90 degrees keep the front visible, so a
    board 95 degrees off-axis is seen by a fisheye wider than 190 degrees.
    """
    for name, v in (("off_axis_deg", off_axis_deg), ("azimuth_deg", azimuth_deg), ("tilt_deg", tilt_deg),
                    ("tilt_azimuth_deg", tilt_azimuth_deg), ("roll_deg", roll_deg)):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(v):
            raise ValueError(f"{name} must be a finite number of degrees, got {v!r}")
    if not 0 <= off_axis_deg < 180:
        raise ValueError(f"off_axis_deg must be in [0, 180), got {off_axis_deg}")
    if not -90 < tilt_deg < 90:
        raise ValueError(f"tilt_deg must be in (-90, 90) so that the front stays visible, got {tilt_deg}")
    dist = lay.check_positive("distance", distance)
    th, ph = math.radians(off_axis_deg), math.radians(azimuth_deg)
    direction = np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
    R0 = _axis_rotation(np.array([-math.sin(ph), math.cos(ph), 0.0]), th) if th > 0 else np.eye(3)
    ps = math.radians(tilt_azimuth_deg)
    R_tilt = _axis_rotation(np.array([math.cos(ps), math.sin(ps), 0.0]), math.radians(tilt_deg))
    r = math.radians(roll_deg)
    R_roll = np.array([[math.cos(r), -math.sin(r), 0.0], [math.sin(r), math.cos(r), 0.0], [0.0, 0.0, 1.0]])
    R = R0 @ R_tilt @ R_roll
    t = dist * direction - R @ board.center
    return R, t


def random_board_pose(board: Board, off_axis_deg: float, distance: float,
                      rng: Union[None, int, np.random.Generator] = None, *, max_tilt_deg: float = 30.0,
                      max_roll_deg: float = 180.0, azimuth_deg: Optional[float] = None) -> Pose:
    """:func:`board_pose` with a random azimuth (unless given), a tilt uniform in ``[0, max_tilt_deg]``
    about a random in-plane axis and a roll uniform in ``[-max_roll_deg, max_roll_deg]``."""
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    az = float(gen.uniform(-180.0, 180.0)) if azimuth_deg is None else azimuth_deg
    return board_pose(board, off_axis_deg, distance, azimuth_deg=az,
                      tilt_deg=float(gen.uniform(0.0, max_tilt_deg)),
                      tilt_azimuth_deg=float(gen.uniform(-180.0, 180.0)),
                      roll_deg=float(gen.uniform(-max_roll_deg, max_roll_deg)))
