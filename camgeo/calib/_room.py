"""A synthetic Manhattan room ray-cast through any camgeo camera (test and benchmark scenes).

The room is an axis-aligned box in a gravity-aligned **world frame** that keeps camgeo's conventions:
x right, y **down** (gravity), z forward.  Its walls, floor and ceiling carry procedural, high-contrast
straight 3-D edges along the three axes -- floor tiles, ceiling panels, baseboards, doors and windows with
their frames, shelves with books, posters, wall-panel seams -- and some non-Manhattan clutter: tilted
picture frames, a rug turned by a random yaw, round clocks and plates.

Every pixel is unprojected with the camera's exact inverse (:meth:`camgeo.CameraModel.unproject`), rotated
into the world by ``R_world_from_cam``, intersected with the box and shaded (albedo times a soft point light
under the ceiling).  Antialiasing averages ``supersample x supersample`` rays per pixel.  Pixels whose centre
ray is invalid for the model (or farther than ``max_angle`` from the optical axis) are black (0).

A camera pitched up by ``pitch``, rolled by ``roll`` and turned by ``yaw`` about gravity has
``R_world_from_cam = R_y(yaw) @ R_x(pitch) @ R_z(roll)`` (:func:`camgeo.rotation_from_yaw_pitch_roll`), so its
true up vector in the camera frame is ``R_world_from_cam.T @ (0, -1, 0)`` (:attr:`RoomRender.up`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from ..rotation import rotation_from_yaw_pitch_roll

__all__ = ["RoomRender", "render_room", "render_room_scene", "room_up"]

#: face ids of the box: x = lo / hi (left / right wall), y = lo (ceiling: y points down), y = hi (floor),
#: z = lo / hi (back / front wall)
LEFT, RIGHT, CEILING, FLOOR, BACK, FRONT = range(6)

# An element painted on a face, in the face's 2-D coordinates (a, b):
#   ("rect", a0, a1, b0, b1, rgb)            axis-aligned rectangle
#   ("rot", ca, cb, half_a, half_b, angle, rgb)  rectangle turned by angle (non-Manhattan edges)
#   ("disc", ca, cb, radius, rgb)            a round object (curved edges)
#   ("grid", a0, a1, b0, b1, step_a, step_b, width, rgb)  grid lines (tiles, panels)
Element = Tuple[Any, ...]


@dataclass(frozen=True)
class RoomRender:
    """A rendered room and its ground truth.

    Attributes:
        image: ``(H, W)`` uint8 grey image, or ``(H, W, 3)`` uint8 RGB when rendered with ``color=True``;
            invalid pixels are 0.
        valid: ``(H, W)`` bool, the pixels whose centre ray is valid (and within ``max_angle``).
        up: ``(3,)`` float64 unit vector: the world's up direction ``(0, -1, 0)`` in the camera frame
            (x right, y down, z forward); a level camera has ``up = (0, -1, 0)``.
        R_world_from_cam: ``(3, 3)`` rotation, camera frame -> gravity-aligned world frame.
        room_size: ``(width, height, depth)`` of the box in metres (x, y, z extents).
        position: ``(3,)`` camera centre in the world frame (metres; the box spans ``[lo, hi]`` per axis).
    """

    image: np.ndarray
    valid: np.ndarray
    up: np.ndarray
    R_world_from_cam: np.ndarray
    room_size: Tuple[float, float, float]
    position: np.ndarray


def room_up(R_world_from_cam: Any) -> np.ndarray:
    """The world's up direction in the camera frame: ``R_world_from_cam.T @ (0, -1, 0)``.

    Args:
        R_world_from_cam: 3x3 rotation camera -> gravity-aligned world (y down).

    Returns:
        ``(3,)`` float64 unit vector.
    """
    R = np.asarray(R_world_from_cam, dtype=np.float64)
    if R.shape != (3, 3):
        raise ValueError(f"R_world_from_cam must have shape (3, 3), got {R.shape}")
    return R.T @ np.array([0.0, -1.0, 0.0])


# ------------------------------------------------------------------ the room layout
@dataclass(frozen=True)
class _Room:
    lo: np.ndarray
    hi: np.ndarray
    faces: Tuple[Tuple[np.ndarray, List[Element]], ...]  # (base rgb, elements) per face
    light: np.ndarray


def _rgb(rng: np.random.Generator, lo: float, hi: float) -> np.ndarray:
    base = rng.uniform(lo, hi)
    return np.clip(base + rng.uniform(-0.12, 0.12, 3), 0.02, 0.98)


def _frame(a0: float, a1: float, b0: float, b1: float, w: float, frame: np.ndarray,
           inner: np.ndarray) -> List[Element]:
    return [("rect", a0 - w, a1 + w, b0 - w, b1 + w, frame), ("rect", a0, a1, b0, b1, inner)]


def _wall_elements(rng: np.random.Generator, a_lo: float, a_hi: float, height: float,
                   clutter: bool, door: bool) -> List[Element]:
    """Doors, windows, shelves, posters and seams of one wall; coordinates (a along the wall, b = height)."""
    length = a_hi - a_lo
    out: List[Element] = [("rect", a_lo, a_hi, 0.0, 0.1, _rgb(rng, 0.05, 0.2)),       # baseboard
                          ("rect", a_lo, a_hi, height - 0.06, height, _rgb(rng, 0.7, 0.9))]  # crown
    if rng.random() < 0.5:  # vertical panel seams
        step = rng.uniform(0.8, 1.4)
        out.append(("grid", a_lo, a_hi, 0.1, height - 0.06, step, 1e9, 0.015, _rgb(rng, 0.2, 0.4)))
    slots = np.arange(a_lo + 0.4, a_hi - 1.6, 1.7)
    rng.shuffle(slots)
    for k, a0 in enumerate(slots[: max(1, int(length // 2.2))]):
        kind = "door" if (door and k == 0) else str(rng.choice(["window", "shelf", "poster"]))
        out += _wall_item(rng, kind, float(a0), height, clutter)
    if clutter:
        for _ in range(rng.integers(1, 3)):
            ca, cb = rng.uniform(a_lo + 0.5, a_hi - 0.5), rng.uniform(1.0, height - 0.4)
            out.append(("disc", ca, cb, rng.uniform(0.12, 0.25), _rgb(rng, 0.0, 1.0)))
    return out


def _wall_item(rng: np.random.Generator, kind: str, a0: float, height: float, clutter: bool) -> List[Element]:
    if kind == "door":
        w = rng.uniform(0.8, 1.0)
        out = _frame(a0, a0 + w, 0.0, 2.05, 0.07, _rgb(rng, 0.85, 0.98), _rgb(rng, 0.25, 0.55))
        out += [("rect", a0 + 0.12, a0 + w - 0.12, 0.25, 0.95, _rgb(rng, 0.3, 0.7)),
                ("rect", a0 + 0.12, a0 + w - 0.12, 1.1, 1.9, _rgb(rng, 0.3, 0.7))]
        return out + [("disc", a0 + w - 0.1, 1.0, 0.03, _rgb(rng, 0.8, 1.0))]
    if kind == "window":
        w, b0 = rng.uniform(0.9, 1.5), rng.uniform(0.8, 1.0)
        b1 = min(height - 0.3, b0 + rng.uniform(1.0, 1.4))
        out = _frame(a0, a0 + w, b0, b1, 0.06, _rgb(rng, 0.85, 1.0), _rgb(rng, 0.55, 0.8))
        mid_a, mid_b = a0 + w / 2, (b0 + b1) / 2
        return out + [("rect", mid_a - 0.02, mid_a + 0.02, b0, b1, _rgb(rng, 0.85, 1.0)),
                      ("rect", a0, a0 + w, mid_b - 0.02, mid_b + 0.02, _rgb(rng, 0.85, 1.0))]
    if kind == "shelf":
        w, out = rng.uniform(0.9, 1.5), []
        for b in np.arange(rng.uniform(0.4, 0.7), min(height - 0.5, 2.2), rng.uniform(0.35, 0.5)):
            out.append(("rect", a0, a0 + w, b - 0.03, b, _rgb(rng, 0.1, 0.3)))
            a = a0 + rng.uniform(0.0, 0.2)
            while a < a0 + w - 0.1:  # books: vertical edges
                bw, bh = rng.uniform(0.03, 0.08), rng.uniform(0.18, 0.3)
                out.append(("rect", a, a + bw, b, b + bh, _rgb(rng, 0.05, 0.95)))
                a += bw + rng.uniform(0.0, 0.05)
        return out
    w, hgt = rng.uniform(0.5, 1.2), rng.uniform(0.4, 0.9)
    b0 = rng.uniform(1.0, max(1.05, height - hgt - 0.3))
    if clutter and rng.random() < 0.4:  # a tilted picture: non-Manhattan straight edges
        ang = rng.uniform(0.15, 0.6) * rng.choice([-1, 1])
        return [("rot", a0 + w / 2, b0 + hgt / 2, w / 2, hgt / 2, ang, _rgb(rng, 0.0, 1.0)),
                ("rot", a0 + w / 2, b0 + hgt / 2, w / 2 - 0.05, hgt / 2 - 0.05, ang, _rgb(rng, 0.0, 1.0))]
    return _frame(a0, a0 + w, b0, b0 + hgt, 0.03, _rgb(rng, 0.0, 0.3), _rgb(rng, 0.3, 1.0))


def _make_room(rng: np.random.Generator, room_size: Optional[Sequence[float]], clutter: bool,
               position: Optional[Sequence[float]]) -> Tuple[_Room, np.ndarray]:
    if room_size is None:
        size = np.array([rng.uniform(4.0, 7.0), rng.uniform(2.6, 3.2), rng.uniform(4.5, 8.0)])
    else:
        size = np.asarray(room_size, dtype=np.float64)
        if size.shape != (3,) or not np.all(np.isfinite(size)) or np.any(size < 1.5):
            raise ValueError(f"room_size must be three finite extents >= 1.5 m, got {room_size!r}")
    cam_h = rng.uniform(1.2, 1.7)
    lo = np.array([-size[0] / 2, -(size[1] - cam_h), -size[2] / 2])
    hi = np.array([size[0] / 2, cam_h, size[2] / 2])
    if position is None:
        pos = np.array([rng.uniform(-0.25, 0.25) * size[0], 0.0, rng.uniform(-0.3, 0.1) * size[2]])
    else:
        pos = np.asarray(position, dtype=np.float64)
        if pos.shape != (3,) or not np.all((pos > lo + 0.05) & (pos < hi - 0.05)):
            raise ValueError(f"position must be a point inside the room (lo {lo}, hi {hi}), got {position!r}")
    H = float(size[1])
    walls_a = {LEFT: (lo[2], hi[2]), RIGHT: (lo[2], hi[2]), BACK: (lo[0], hi[0]), FRONT: (lo[0], hi[0])}
    door_wall = int(rng.choice([LEFT, RIGHT, BACK, FRONT]))
    faces: List[Tuple[np.ndarray, List[Element]]] = []
    for face in range(6):
        if face in walls_a:
            a_lo, a_hi = walls_a[face]
            faces.append((_rgb(rng, 0.45, 0.8), _wall_elements(rng, a_lo, a_hi, H, clutter, face == door_wall)))
        elif face == FLOOR:
            faces.append((_rgb(rng, 0.3, 0.6), _floor_elements(rng, lo, hi, clutter)))
        else:
            step = rng.uniform(0.55, 0.65)
            elems: List[Element] = [("grid", lo[0], hi[0], lo[2], hi[2], step, step, 0.02, _rgb(rng, 0.4, 0.6))]
            elems.append(("rect", -0.6, 0.6, -0.3, 0.3, np.array([0.98, 0.98, 0.95])))  # a light panel
            faces.append((_rgb(rng, 0.75, 0.9), elems))
    light = np.array([0.0, lo[1] + 0.3, 0.0])
    return _Room(lo, hi, tuple(faces), light), pos


def _floor_elements(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray, clutter: bool) -> List[Element]:
    step = rng.uniform(0.4, 0.7)
    out: List[Element] = [("grid", lo[0], hi[0], lo[2], hi[2], step, step, 0.012, _rgb(rng, 0.05, 0.2))]
    if clutter:
        ca, cb = rng.uniform(-0.5, 0.5), rng.uniform(-0.5, 0.5)
        ang = rng.uniform(0.2, 1.2)
        out.append(("rot", ca, cb, rng.uniform(0.6, 1.0), rng.uniform(0.4, 0.7), ang, _rgb(rng, 0.1, 0.9)))
        out.append(("rot", ca, cb, 0.3, 0.2, ang, _rgb(rng, 0.1, 0.9)))
    return out


# ------------------------------------------------------------------ shading
def _paint(elements: Sequence[Element], a: np.ndarray, b: np.ndarray, rgb: np.ndarray) -> None:
    for el in elements:
        kind = el[0]
        if kind == "rect":
            m = (a >= el[1]) & (a <= el[2]) & (b >= el[3]) & (b <= el[4])
        elif kind == "rot":
            c, s = math.cos(el[5]), math.sin(el[5])
            da, db = a - el[1], b - el[2]
            m = (np.abs(c * da + s * db) <= el[3]) & (np.abs(-s * da + c * db) <= el[4])
        elif kind == "disc":
            m = (a - el[1]) ** 2 + (b - el[2]) ** 2 <= el[3] ** 2
        else:  # grid
            _, a0, a1, b0, b1, sa, sb, w, _col = el
            inside = (a >= a0) & (a <= a1) & (b >= b0) & (b <= b1)
            fa = np.abs(((a - a0) + sa / 2) % sa - sa / 2) <= w / 2
            fb = np.abs(((b - b0) + sb / 2) % sb - sb / 2) <= w / 2
            m = inside & (fa | fb)
        rgb[m] = el[-1]


def _face_coords(face: int, p: np.ndarray, hi_y: float) -> Tuple[np.ndarray, np.ndarray]:
    if face in (LEFT, RIGHT):
        return p[:, 2], hi_y - p[:, 1]
    if face in (BACK, FRONT):
        return p[:, 0], hi_y - p[:, 1]
    return p[:, 0], p[:, 2]


def _shade(room: _Room, origin: np.ndarray, d: np.ndarray) -> np.ndarray:
    """RGB radiance in [0, 1] of world rays ``d`` (n, 3) from ``origin``."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_axis = (np.where(d > 0, room.hi, room.lo) - origin) / d  # the wall ahead on each axis
    t_axis[~(t_axis > 0)] = np.inf  # d == 0 gives inf or nan: never that axis
    axis = np.argmin(t_axis, axis=1)
    rows = np.arange(len(d))
    t = t_axis[rows, axis]
    face = 2 * axis + (d[rows, axis] > 0)
    p = origin + t[:, None] * d
    rgb = np.zeros((len(d), 3))
    normals = np.zeros((len(d), 3))
    normals[rows, axis] = np.where(face % 2 == 1, -1.0, 1.0)  # pointing into the room
    for f in range(6):
        idx = np.nonzero(face == f)[0]
        if idx.size == 0:
            continue
        base, elements = room.faces[f]
        a, b = _face_coords(f, p[idx], float(room.hi[1]))
        col = np.broadcast_to(base, (idx.size, 3)).copy()
        _paint(elements, a, b, col)
        rgb[idx] = col
    to_light = room.light - p
    dist = np.linalg.norm(to_light, axis=1)
    lambert = np.clip(np.sum(normals * to_light, axis=1) / np.maximum(dist, 1e-9), 0.0, 1.0)
    light = 0.35 + 0.65 * lambert * 9.0 / (9.0 + dist ** 2)
    return np.asarray(rgb * light[:, None])


# ------------------------------------------------------------------ rendering
def _rotation(R_world_from_cam: Any, pitch: float, roll: float, yaw: float) -> np.ndarray:
    if R_world_from_cam is None:
        return np.asarray(rotation_from_yaw_pitch_roll(yaw, pitch, roll), dtype=np.float64)
    R = np.asarray(R_world_from_cam, dtype=np.float64)
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise ValueError(f"R_world_from_cam must be a finite 3x3 rotation, got shape {R.shape}")
    if np.abs(R @ R.T - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0:
        raise ValueError("R_world_from_cam must be a proper rotation (orthonormal, det +1)")
    if (pitch, roll, yaw) != (0.0, 0.0, 0.0):
        raise ValueError("give either R_world_from_cam or pitch / roll / yaw, not both")
    return R


def _rays(camera: Any, offsets: np.ndarray, max_angle: Optional[float], v0: int,
          v1: int) -> Tuple[np.ndarray, np.ndarray]:
    """Camera rays of rows ``v0:v1`` at every sub-pixel offset: ``(rows, W, S, 3)`` and valid ``(rows, W, S)``."""
    u = np.arange(camera.width, dtype=np.float64)
    v = np.arange(v0, v1, dtype=np.float64)
    uu, vv = np.meshgrid(u, v)
    uv = np.stack([uu, vv], axis=-1)[:, :, None, :] + offsets[None, None]
    rays, valid = camera.unproject(uv)
    rays, valid = np.asarray(rays, dtype=np.float64), np.asarray(valid, dtype=bool)
    if max_angle is not None:
        valid &= rays[..., 2] >= math.cos(max_angle)
    return rays, valid


def render_room_scene(camera: Any, R_world_from_cam: Any = None, *, pitch: float = 0.0, roll: float = 0.0,
                      yaw: float = 0.0, seed: int = 0, supersample: int = 2, color: bool = False,
                      clutter: bool = True, noise: float = 0.0, max_angle: Optional[float] = None,
                      room_size: Optional[Sequence[float]] = None,
                      position: Optional[Sequence[float]] = None) -> RoomRender:
    """Render a synthetic Manhattan room through ``camera`` and return the image with its ground truth.

    Args:
        camera: any (unbatched) camgeo camera; it sets the image size (use ``camera.scaled(s)`` for a
            smaller image).
        R_world_from_cam: 3x3 rotation camera -> gravity-aligned world frame (y down); when ``None`` it is
            ``R_y(yaw) @ R_x(pitch) @ R_z(roll)``.
        pitch: upward pitch of the optical axis, radians (the axis lands at latitude ``-pitch``).
        roll: roll about the optical axis, radians (``R_erp_from_cam = R_x(pitch) @ R_z(roll)``).
        yaw: heading about gravity, radians (``R_y`` maps +z towards +x).
        seed: the room layout (size, camera position, textures, clutter) and the noise are drawn from it.
        supersample: rays per pixel side (antialiasing); 1 renders the pixel centres only.
        color: return ``(H, W, 3)`` RGB instead of ``(H, W)`` grey.
        clutter: add the non-Manhattan objects (tilted pictures, a turned rug, discs).
        noise: standard deviation of added Gaussian noise in grey levels (0..255).
        max_angle: rays farther than this from the optical axis (radians) are black, as outside a
            fisheye's image circle; ``None``: only the model's own domain.
        room_size: ``(width, height, depth)`` in metres; drawn from ``seed`` when ``None``.
        position: camera centre in the world frame; drawn from ``seed`` when ``None``.

    Returns:
        A :class:`RoomRender` (image, valid mask, true up vector, rotation, room size, position).

    Raises:
        ValueError: a batched camera, a non-rotation, ``supersample`` < 1, a negative ``noise``, a
            ``room_size`` or ``position`` outside its range.
    """
    if getattr(camera, "batch_shape", ()) != ():
        raise ValueError("camera must be a single (unbatched) camgeo camera")
    if isinstance(supersample, bool) or not isinstance(supersample, (int, np.integer)) or supersample < 1:
        raise ValueError(f"supersample must be a whole number >= 1, got {supersample!r}")
    if not (math.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise must be a finite number >= 0, got {noise!r}")
    R = _rotation(R_world_from_cam, float(pitch), float(roll), float(yaw))
    rng = np.random.default_rng(seed)
    room, pos = _make_room(rng, room_size, clutter, position)
    s = int(supersample)
    g = (np.arange(s) + 0.5) / s - 0.5
    offsets = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    W, H = camera.width, camera.height
    out = np.zeros((H, W, 3))
    valid = np.zeros((H, W), dtype=bool)
    step = max(1, 250_000 // max(1, W * s * s))
    for v0 in range(0, H, step):
        v1 = min(H, v0 + step)
        rays, ok = _rays(camera, offsets, max_angle, v0, v1)
        _, ok_c = _rays(camera, np.zeros((1, 2)), max_angle, v0, v1)
        flat = ok.reshape(-1)
        flat_col = np.zeros((flat.size, 3))
        flat_col[flat] = _shade(room, pos, rays.reshape(-1, 3)[flat] @ R.T)
        col = flat_col.reshape(ok.shape + (3,))
        n = np.maximum(ok.sum(axis=2), 1)[..., None]
        out[v0:v1] = np.where(ok_c[..., 0, None], col.sum(axis=2) / n, 0.0)
        valid[v0:v1] = ok_c[..., 0]
    img = out * 255.0
    if noise > 0:
        img = img + rng.normal(0.0, noise, img.shape)
    img = np.where(valid[..., None], np.clip(np.rint(img), 0, 255), 0).astype(np.uint8)
    if not color:
        grey = img.astype(np.float64) @ np.array([0.299, 0.587, 0.114])
        img = np.clip(np.rint(grey), 0, 255).astype(np.uint8)
    size = (float(room.hi[0] - room.lo[0]), float(room.hi[1] - room.lo[1]), float(room.hi[2] - room.lo[2]))
    return RoomRender(img, valid, room_up(R), R, size, pos)


def render_room(camera: Any, R_world_from_cam: Any = None, *, pitch: float = 0.0, roll: float = 0.0,
                yaw: float = 0.0, seed: int = 0, supersample: int = 2, color: bool = False, clutter: bool = True,
                noise: float = 0.0, max_angle: Optional[float] = None,
                room_size: Optional[Sequence[float]] = None, position: Optional[Sequence[float]] = None) -> np.ndarray:
    """The image of :func:`render_room_scene` alone: ``(H, W)`` (or ``(H, W, 3)`` with ``color``) uint8.

    The true up vector of the same pose is :func:`room_up` of ``R_world_from_cam`` (or of
    :func:`camgeo.rotation_from_yaw_pitch_roll` ``(yaw, pitch, roll)``); every argument is that of
    :func:`render_room_scene`.
    """
    return render_room_scene(camera, R_world_from_cam, pitch=pitch, roll=roll, yaw=yaw, seed=seed,
                             supersample=supersample, color=color, clutter=clutter, noise=noise,
                             max_angle=max_angle, room_size=room_size, position=position).image
