"""Shading and rasterisation: :func:`render` ray-casts a :class:`Scene` through any camera.

For each pixel the camera's unit ray (``camera.rays()``, cached per camera) is rotated into
the world and intersected exactly with every primitive, so the depth is the exact range.
Albedo comes from procedural textures anchored in world or object coordinates with a fixed
metric scale; shading is Lambert plus ambient with point lights (indoor) or the sun
(outdoor) and depends only on the surface point, never on the viewer.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Dict, Optional, Tuple

import numpy as np

from camgeo.cameras.base import CameraModel

from ..sample import Sample, rotation_from_yaw_pitch_roll
from . import scene as pattern  # the pattern ids: pattern.CHECKER, ...
from .scene import _SKY, Scene, _intersect, _to_local, _to_world

__all__ = ["Pose", "RenderResult", "render"]


# ------------------------------------------------------------------ shading
def _surface_normals_and_coords(
    scene: Scene, points: np.ndarray, sid: np.ndarray, dirs: np.ndarray
) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Unit normals facing free space, texture coordinates of hit points, and the texture frame's normal axis."""
    n = np.zeros_like(points)
    q = np.zeros_like(points)
    nax = np.ones(sid.shape, dtype=np.int8)  # ground: y
    off = scene._offsets()
    if scene.room is not None:
        sel = np.flatnonzero(sid < 6)
        if sel.size:
            face = sid[sel]
            axis = face // 2
            nax[sel] = axis
            fwd = face % 2  # 1: exit through the +axis face
            n[sel, axis] = np.where(fwd == 1, -1.0, 1.0)
            q[sel] = points[sel]
            q[sel, axis] = 0.0
    for k, (c, h, yaw) in enumerate(zip(scene.box_centres, scene.box_half, scene.box_yaw)):
        sel = np.flatnonzero(sid == off["box"] + k)
        if not sel.size:
            continue
        local = _to_local(points[sel].astype(np.float64) - c, yaw)
        rel = np.abs(local) / h
        axis = np.argmax(rel, axis=1)
        nl = np.zeros_like(local)
        rows = np.arange(sel.size)
        nl[rows, axis] = np.sign(local[rows, axis])
        nax[sel] = axis
        n[sel] = _to_world(nl, yaw)
        local[rows, axis] = 0.0
        q[sel] = local + h  # texture anchored to the object's corner
    for k, (c, _r) in enumerate(zip(scene.sphere_centres, scene.sphere_radii)):
        sel = np.flatnonzero(sid == off["sphere"] + k)
        if not sel.size:
            continue
        v = points[sel].astype(np.float64) - c
        n[sel] = v / np.linalg.norm(v, axis=1, keepdims=True)
        q[sel] = v
        nax[sel] = np.argmax(np.abs(v), axis=1)
    if scene.ground_y is not None:
        sel = np.flatnonzero(sid == off["ground"])
        n[sel, 1] = -1.0
        q[sel] = points[sel]
        q[sel, 1] = 0.0
    if scene.sky_radius is not None:
        sel = np.flatnonzero(sid == off["sky"])
        v = points[sel].astype(np.float64)
        n[sel] = -v / np.linalg.norm(v, axis=1, keepdims=True)
        q[sel] = v
        nax[sel] = np.argmax(np.abs(v), axis=1)
    return n, q, nax


def _albedo(scene: Scene, q: np.ndarray, sid: np.ndarray, nax: Optional[np.ndarray] = None,
            texture_scale: float = 1.0) -> np.ndarray:
    mats = scene.materials
    ca = np.array([m.colour_a for m in mats], dtype=np.float32).reshape(-1, 3)
    cb = np.array([m.colour_b for m in mats], dtype=np.float32).reshape(-1, 3)
    pat = np.array([m.pattern for m in mats], dtype=np.int8)
    scale = np.array([m.scale for m in mats], dtype=np.float32)
    if texture_scale != 1.0:  # the texture-scale diagnostic: every period times the factor
        scale = scale * np.float32(texture_scale)
    axis = np.array([m.axis for m in mats], dtype=np.int8)
    p = pat[sid]
    s = scale[sid][:, None]
    val = np.zeros(sid.shape, dtype=np.float32)
    sel = np.flatnonzero(p == pattern.CHECKER)
    if sel.size:
        cells = np.floor(q[sel] / s[sel]).astype(np.int64).sum(axis=1)
        val[sel] = (cells & 1).astype(np.float32)
    sel = np.flatnonzero(p == pattern.STRIPES)
    if sel.size:
        coord = q[sel, axis[sid[sel]]] / s[sel, 0]
        val[sel] = (np.floor(coord).astype(np.int64) & 1).astype(np.float32)
    sel = np.flatnonzero(p == pattern.WAVES)
    if sel.size:
        k = (2 * math.pi) * scene.waves.T.astype(np.float32)
        ph = np.sin((q[sel] / s[sel]) @ k + scene.wave_phase.astype(np.float32))
        val[sel] = 0.5 + ph.sum(axis=1) / 6.0
    _albedo_structured(p, q, sid, s[:, 0], axis, val)
    if nax is not None and np.any(p >= pattern.NOISE):
        _albedo_v3(p, q, nax, s[:, 0], val)
    base = ca[sid]
    return base + (cb[sid] - base) * val[:, None]


def _hash01(cells: np.ndarray) -> np.ndarray:
    """A deterministic pseudo-random value in [0, 1) per integer cell (``(N, k)`` int64)."""
    h = np.zeros(cells.shape[0], dtype=np.uint64)
    for j in range(cells.shape[1]):
        h = (h ^ cells[:, j].astype(np.uint64)) * np.uint64(0x9E3779B97F4A7C15)
        h ^= h >> np.uint64(29)
    return (h >> np.uint64(40)).astype(np.float32) / np.float32(1 << 24)


def _albedo_structured(p: np.ndarray, q: np.ndarray, sid: np.ndarray, s: np.ndarray, axis: np.ndarray,
                       val: np.ndarray) -> None:
    """Bricks, tiles and planks: cells with mortar / grout / seams and per-cell tone (in place)."""
    with np.errstate(over="ignore"):
        sel = np.flatnonzero(p == pattern.BRICKS)
        if sel.size:  # running bond: courses of height s/3 along ``axis``, bricks of length s
            a = axis[sid[sel]].astype(np.int64)
            qs = q[sel] / s[sel, None]
            rows = np.arange(sel.size)
            course_f = qs[rows, a] * 3.0
            along = qs.sum(axis=1) - qs[rows, a] + 0.5 * (np.floor(course_f) % 2)
            fr_c, fr_a = course_f - np.floor(course_f), along - np.floor(along)
            mortar = (fr_c < 0.12) | (fr_a < 0.04)
            cells = np.stack([np.floor(course_f), np.floor(along)], axis=1).astype(np.int64)
            val[sel] = np.where(mortar, 1.0, 0.25 * _hash01(cells))
        sel = np.flatnonzero(p == pattern.TILES)
        if sel.size:  # square tiles of side s with grout lines
            qs = q[sel] / s[sel, None]
            fr = qs - np.floor(qs)
            grout = (np.minimum(fr, 1 - fr) < 0.03).sum(axis=1) >= 2  # the normal axis is constant 0
            val[sel] = np.where(grout, 1.0, 0.2 * _hash01(np.floor(qs).astype(np.int64)))
        sel = np.flatnonzero(p == pattern.PLANKS)
        if sel.size:  # boards of width s across ``axis``, each with its own tone and grain
            a = axis[sid[sel]].astype(np.int64)
            qs = q[sel] / s[sel, None]
            rows = np.arange(sel.size)
            across = qs[rows, a]
            board = np.floor(across)
            grain = qs.sum(axis=1) - across
            seam = (across - board) < 0.04
            tone = _hash01(np.stack([board, np.floor(grain / 8.0 + _hash01(board[:, None].astype(np.int64)))],
                                    axis=1).astype(np.int64))
            val[sel] = np.where(seam, 1.0, 0.5 * tone + 0.08 * np.sin(grain * 9.0 + board))


def _uv(q: np.ndarray, nax: np.ndarray, s: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """The two in-surface texture coordinates (the axes other than the normal one), in periods."""
    first = np.where(nax == 0, 1, 0)
    second = np.where(nax == 2, 1, 2)
    rows = np.arange(q.shape[0])
    return q[rows, first] / s, q[rows, second] / s


def _value_noise(u: np.ndarray, v: np.ndarray, salt: int) -> np.ndarray:
    """Smooth value noise in [0, 1): hashed lattice values, bilinear with a smoothstep."""
    iu, iv = np.floor(u), np.floor(v)
    fu, fv = u - iu, v - iv
    fu, fv = fu * fu * (3 - 2 * fu), fv * fv * (3 - 2 * fv)
    iu, iv = iu.astype(np.int64), iv.astype(np.int64)
    salt_col = np.full(iu.shape, salt, dtype=np.int64)

    def corner(du: int, dv: int) -> np.ndarray:
        return _hash01(np.stack([iu + du, iv + dv, salt_col], axis=1))

    top = corner(0, 0) + (corner(1, 0) - corner(0, 0)) * fu
    bot = corner(0, 1) + (corner(1, 1) - corner(0, 1)) * fu
    return (top + (bot - top) * fv).astype(np.float32)


def _albedo_v3(p: np.ndarray, q: np.ndarray, nax: np.ndarray, s: np.ndarray, val: np.ndarray) -> None:
    """The world-version-3 families (noise, dots, grid, marble, parquet), in place; 2-D in the surface."""
    with np.errstate(over="ignore"):
        sel = np.flatnonzero(p == pattern.NOISE)
        if sel.size:  # two octaves of value noise, period s
            u, v = _uv(q[sel], nax[sel], s[sel])
            val[sel] = 0.65 * _value_noise(u, v, 1) + 0.35 * _value_noise(2.7 * u + 0.3, 2.7 * v, 2)
        sel = np.flatnonzero(p == pattern.DOTS)
        if sel.size:  # a dot of radius 0.2-0.35 s (per cell) in every cell of side s
            u, v = _uv(q[sel], nax[sel], s[sel])
            cu, cv = np.floor(u), np.floor(v)
            r = 0.2 + 0.15 * _hash01(np.stack([cu, cv], axis=1).astype(np.int64))
            val[sel] = (np.hypot(u - cu - 0.5, v - cv - 0.5) < r).astype(np.float32)
        sel = np.flatnonzero(p == pattern.GRID)
        if sel.size:  # lines every s (5 % wide) and fainter lines every s / 4
            u, v = _uv(q[sel], nax[sel], s[sel])
            major = np.minimum(_edge(u), _edge(v)) < 0.025
            minor = np.minimum(_edge(4 * u), _edge(4 * v)) < 0.05
            val[sel] = np.where(major, 1.0, np.where(minor, 0.4, 0.0)).astype(np.float32)
        sel = np.flatnonzero(p == pattern.MARBLE)
        if sel.size:  # veins: a sine of period s bent by noise
            u, v = _uv(q[sel], nax[sel], s[sel])
            turb = _value_noise(1.5 * u, 1.5 * v, 3) + 0.5 * _value_noise(3.1 * u, 3.1 * v, 4)
            val[sel] = (np.abs(np.sin(math.pi * (u + 0.6 * v + 2.5 * turb))) ** 6).astype(np.float32)
        sel = np.flatnonzero(p == pattern.PARQUET)
        if sel.size:  # squares of side s, alternately three boards along u and along v
            u, v = _uv(q[sel], nax[sel], s[sel])
            cu, cv = np.floor(u), np.floor(v)
            along_u = ((cu + cv).astype(np.int64) & 1) == 0
            across = np.where(along_u, v - cv, u - cu) * 3.0
            board = np.floor(across)
            seam = (across - board < 0.06) | (np.minimum(_edge(u), _edge(v)) < 0.02)
            tone = _hash01(np.stack([cu, cv, board], axis=1).astype(np.int64))
            val[sel] = np.where(seam, 1.0, 0.45 * tone).astype(np.float32)


def _edge(x: np.ndarray) -> np.ndarray:
    """Distance of ``x`` to the nearest integer."""
    f = x - np.floor(x)
    return np.minimum(f, 1 - f)


def _shade(scene: Scene, points: np.ndarray, normals: np.ndarray, sid: np.ndarray) -> np.ndarray:
    kinds = scene.surface_kinds()[sid]
    amb = np.float32(scene.ambient)
    if scene.light is not None:
        lights = scene.light.reshape(-1, 3).astype(np.float32)
        power = np.ones(len(lights)) if scene.light_power is None else scene.light_power
        total = np.zeros(points.shape[0], dtype=np.float32)
        for pos, pw in zip(lights, power):
            lv = pos - points
            dist = np.linalg.norm(lv, axis=1)
            lam = np.maximum((normals * lv).sum(axis=1) / np.maximum(dist, 1e-6), 0)
            total += np.float32(pw) * lam / (1.0 + 0.03 * dist * dist)
        shade = amb + (1 - amb) * total
    elif scene.sun is not None:
        lam = np.maximum(-(normals @ scene.sun.astype(np.float32)), 0)
        shade = amb + (1 - amb) * lam
    else:
        shade = np.ones(points.shape[0], dtype=np.float32)
    return np.where(kinds == _SKY, np.float32(1.0), shade).astype(np.float32)


# ------------------------------------------------------------------- camera
@functools.lru_cache(maxsize=16)
def _camera_rays(camera: CameraModel) -> Tuple[np.ndarray, np.ndarray]:
    rays, valid = camera.rays()
    rays = np.asarray(rays, dtype=np.float64).reshape(-1, 3)
    idx = np.flatnonzero(np.asarray(valid).reshape(-1))
    r = rays[idx]
    r /= np.linalg.norm(r, axis=1, keepdims=True)
    r = r.astype(np.float32)
    r.setflags(write=False)
    idx.setflags(write=False)
    return idx, r


@dataclasses.dataclass(frozen=True)
class Pose:
    """Camera pose in the scene: ``x_world = R_world_from_cam @ x_cam + t_world_from_cam``."""

    R_world_from_cam: np.ndarray
    t_world_from_cam: np.ndarray
    yaw: float = 0.0
    pitch: float = 0.0
    roll: float = 0.0

    @classmethod
    def from_angles(cls, position: Any, yaw: float = 0.0, pitch: float = 0.0, roll: float = 0.0) -> Pose:
        """Pose at ``position`` with ``R = R_y(yaw) @ R_x(pitch) @ R_z(roll)`` (radians, pitch up)."""
        R = rotation_from_yaw_pitch_roll(yaw, pitch, roll)
        return cls(R, np.asarray(position, dtype=np.float64).reshape(3), float(yaw), float(pitch), float(roll))


@dataclasses.dataclass(frozen=True, eq=False)
class RenderResult:
    """A rendered view.

    Attributes:
        image: ``(H, W, 3)`` uint8 RGB.
        depth: ``(H, W)`` float32 range (metres); 0 where the camera has no ray.
        valid: ``(H, W)`` bool: the pixel has a ray and hit a real surface (not the sky).
        surface_id: ``(H, W)`` int16 surface id (-1 where no ray).
        sample: the same view as a :class:`~dac_models.data.Sample`.
    """

    image: np.ndarray
    depth: np.ndarray
    valid: np.ndarray
    surface_id: np.ndarray
    sample: Sample


def render(
    scene: Scene,
    camera: CameraModel,
    pose: Pose,
    sky_is_valid: bool = False,
    meta: Optional[Dict[str, Any]] = None,
    texture_scale: float = 1.0,
) -> RenderResult:
    """Ray-cast ``scene`` through ``camera`` at ``pose``.

    Args:
        scene: the scene.
        camera: any ``camgeo`` camera; its pixel-centre rays are cached per camera.
        pose: camera pose (``R_world_from_cam``, ``t_world_from_cam``).
        sky_is_valid: also mark sky-dome pixels valid (their depth is the dome distance).
        meta: extra entries for the sample's ``meta``.
        texture_scale: every texture's period (cell, brick, plank, wave length) times this
            factor; geometry, shading and depth are unchanged (the texture-scale diagnostic:
            ``1.0`` renders exactly what it rendered before the option existed).

    Returns:
        :class:`RenderResult` with image, exact range depth, valid mask and the Sample.
    """
    if not isinstance(camera, CameraModel):
        raise TypeError(f"camera must be a camgeo camera, got {type(camera).__name__}")
    if not isinstance(scene, Scene):
        raise TypeError(f"scene must be a Scene, got {type(scene).__name__}")
    texture_scale = float(texture_scale)
    if not (math.isfinite(texture_scale) and texture_scale > 0):
        raise ValueError(f"texture_scale must be a positive finite factor, got {texture_scale}")
    R = np.asarray(pose.R_world_from_cam, dtype=np.float64)
    t = np.asarray(pose.t_world_from_cam, dtype=np.float64).reshape(3)
    idx, rays = _camera_rays(camera)
    h, w = camera.height, camera.width
    dirs = rays @ R.T.astype(np.float32)
    t_hit, sid = _intersect(scene, t, dirs)
    hit = sid >= 0  # all True in a closed room or under a sky dome
    if hit.all():
        hs = np.arange(hit.size)
        sid_h, dirs_h, t_h = sid, dirs, t_hit
    else:
        hs = np.flatnonzero(hit)
        sid_h, dirs_h, t_h = sid[hs], dirs[hs], t_hit[hs]
    pts = t.astype(np.float32) + dirs_h * t_h[:, None]
    normals, q, nax = _surface_normals_and_coords(scene, pts, sid_h, dirs_h)
    normals = normals.astype(np.float32)
    q = q.astype(np.float32)
    albedo = _albedo(scene, q, sid_h, nax, texture_scale)
    colour = albedo * _shade(scene, pts, normals, sid_h)[:, None]
    if scene.tint != (1.0, 1.0, 1.0):
        colour = colour * np.asarray(scene.tint, dtype=np.float32)

    npx = h * w
    rgb = np.clip(colour * 255.0 + 0.5, 0, 255).astype(np.uint8)
    real = scene.surface_kinds()[sid_h] != _SKY if not sky_is_valid else np.ones(hs.size, dtype=bool)
    if hs.size == npx:  # every pixel has a ray and a hit: no scatter needed
        image, depth, surf, valid = rgb, t_h, sid_h, real
    else:
        image = np.zeros((npx, 3), dtype=np.uint8)
        depth = np.zeros(npx, dtype=np.float32)
        valid = np.zeros(npx, dtype=bool)
        surf = np.full(npx, -1, dtype=np.int16)
        pix = idx[hs]
        image[pix] = rgb
        depth[pix] = t_h
        surf[pix] = sid_h
        valid[pix[real]] = True
    image = image.reshape(h, w, 3)
    depth = depth.reshape(h, w)
    valid = valid.reshape(h, w)
    surf = surf.reshape(h, w)
    info: Dict[str, Any] = {
        "t_world_from_cam": t.tolist(),
        "yaw": pose.yaw,
        "pitch": pose.pitch,
        "roll": pose.roll,
        "gravity_known": True,
        "synthetic": True,
    }
    if meta:
        info.update(meta)
    sample = Sample(
        image=image,
        depth=depth,
        depth_kind="range",
        valid=valid,
        camera=camera,
        R_gravity_from_cam=R,
        dataset=f"synthetic-{scene.kind}",
        depth_cap=scene.depth_cap,
        meta=info,
    )
    return RenderResult(image=image, depth=depth, valid=valid, surface_id=surf, sample=sample)
