"""Scene description and exact ray/primitive intersection of the synthetic renderer.

A :class:`Scene` is a handful of analytic primitives in a gravity-aligned world frame with
+y pointing down: the inside of a room box, solid boxes turned about the vertical axis,
spheres, a ground plane and a sky dome.  :meth:`Scene.intersect` returns the exact first hit
of each ray (closed-form slabs, quadratics and planes), so depth is the exact range.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

__all__ = ["Material", "Scene", "PLAIN", "CHECKER", "STRIPES", "WAVES", "BRICKS", "TILES", "PLANKS",
           "NOISE", "DOTS", "GRID", "MARBLE", "PARQUET", "PATTERNS"]

PLAIN, CHECKER, STRIPES, WAVES, BRICKS, TILES, PLANKS = 0, 1, 2, 3, 4, 5, 6
#: the families added with world version 3 (value noise, polka dots, line grid, veined marble, parquet)
NOISE, DOTS, GRID, MARBLE, PARQUET = 7, 8, 9, 10, 11
#: texture family name -> pattern code (the families a scene sampler can include or hold out)
PATTERNS: Dict[str, int] = {"plain": PLAIN, "checker": CHECKER, "stripes": STRIPES, "waves": WAVES,
                            "bricks": BRICKS, "tiles": TILES, "planks": PLANKS, "noise": NOISE, "dots": DOTS,
                            "grid": GRID, "marble": MARBLE, "parquet": PARQUET}

_EPS_T = 1e-5  # smallest accepted hit distance (metres)

# surface kinds
_ROOM, _BOX, _SPHERE, _GROUND, _SKY = 0, 1, 2, 3, 4


@dataclasses.dataclass(frozen=True)
class Material:
    """A procedural texture with a fixed metric scale.

    Attributes:
        colour_a: RGB in [0, 1] where the pattern is 0.
        colour_b: RGB in [0, 1] where the pattern is 1.
        pattern: one of :data:`PATTERNS` (``PLAIN``, ``CHECKER``, ``STRIPES``, ``WAVES``,
            ``BRICKS``, ``TILES``, ``PLANKS``; world version 3 adds ``NOISE``, ``DOTS``, ``GRID``,
            ``MARBLE``, ``PARQUET``).
        scale: pattern period / cell size in metres (brick length, tile side, plank width).
        axis: coordinate (0 x, 1 y, 2 z, object frame) that stripes, brick courses and
            planks vary along.
    """

    colour_a: Tuple[float, float, float]
    colour_b: Tuple[float, float, float] = (0.0, 0.0, 0.0)
    pattern: int = PLAIN
    scale: float = 0.5
    axis: int = 1

    def __post_init__(self) -> None:
        if self.pattern not in PATTERNS.values():
            raise ValueError(f"Material.pattern must be one of 0..{len(PATTERNS) - 1}, got {self.pattern}")
        if not (self.scale > 0 and math.isfinite(self.scale)):
            raise ValueError(f"Material.scale must be a positive number of metres, got {self.scale}")
        if self.axis not in (0, 1, 2):
            raise ValueError(f"Material.axis must be 0, 1 or 2, got {self.axis}")


def _arr(x: Any, shape: Tuple[int, ...], name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64).reshape(shape) if np.size(x) else np.zeros(shape)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite")
    return a


@dataclasses.dataclass(frozen=True, eq=False)
class Scene:
    """Analytic scene in a y-down, gravity-aligned world frame (metres).

    Attributes:
        kind: ``"indoor"`` or ``"outdoor"`` (names the dataset of rendered samples).
        room: ``(lo, hi)`` corners of the room box whose *inside* is free space, or None.
        box_centres, box_half, box_yaw: ``(B, 3)``, ``(B, 3)``, ``(B,)`` solid boxes,
            each turned by ``yaw`` about the vertical (y) axis.
        sphere_centres, sphere_radii: ``(S, 3)``, ``(S,)`` solid spheres.
        ground_y: height of an infinite ground plane (free space is ``y < ground_y``), or None.
        sky_radius: radius of a sky dome centred at the world origin, or None.
        materials: one material per surface id, in the order room faces
            (-x, +x, ceiling -y, floor +y, -z, +z), boxes, spheres, ground, sky.
        light: indoor point-light position ``(3,)``, or ``(L, 3)`` positions of several lights, or None.
        light_power: relative power of each light (default 1 each).
        tint: RGB factor applied to the shaded colour (light colour / exposure).
        sun: outdoor unit direction the sunlight travels along, or None.
        ambient: ambient shading term in [0, 1].
        waves: ``(3, 3)`` unit wave directions of the ``WAVES`` pattern.
        wave_phase: ``(3,)`` phases of those waves.
        depth_cap: the depth cap of samples rendered from this scene.
        layout: free-form name of the layout the sampler drew (``"box"``, ``"L"``, ...).
    """

    kind: str
    room: Optional[Tuple[np.ndarray, np.ndarray]] = None
    box_centres: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    box_half: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    box_yaw: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0,)))
    sphere_centres: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))
    sphere_radii: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0,)))
    ground_y: Optional[float] = None
    sky_radius: Optional[float] = None
    materials: Sequence[Material] = ()
    light: Optional[np.ndarray] = None
    light_power: Optional[np.ndarray] = None
    tint: Tuple[float, float, float] = (1.0, 1.0, 1.0)
    sun: Optional[np.ndarray] = None
    ambient: float = 0.35
    waves: np.ndarray = dataclasses.field(
        default_factory=lambda: np.array([[0.8, 0.0, 0.6], [0.0, 0.6, 0.8], [0.6, 0.8, 0.0]])
    )
    wave_phase: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(3))
    depth_cap: float = 80.0
    layout: str = ""

    def __post_init__(self) -> None:
        if self.kind not in ("indoor", "outdoor"):
            raise ValueError(f"Scene.kind must be 'indoor' or 'outdoor', got {self.kind!r}")
        set_ = functools.partial(object.__setattr__, self)
        b = len(np.atleast_1d(self.box_yaw)) if np.size(self.box_yaw) else 0
        s = len(np.atleast_1d(self.sphere_radii)) if np.size(self.sphere_radii) else 0
        set_("box_centres", _arr(self.box_centres, (b, 3), "box_centres"))
        set_("box_half", _arr(self.box_half, (b, 3), "box_half"))
        set_("box_yaw", _arr(self.box_yaw, (b,), "box_yaw"))
        set_("sphere_centres", _arr(self.sphere_centres, (s, 3), "sphere_centres"))
        set_("sphere_radii", _arr(self.sphere_radii, (s,), "sphere_radii"))
        if np.any(self.box_half <= 0):
            raise ValueError("Scene.box_half must be > 0")
        if np.any(self.sphere_radii <= 0):
            raise ValueError("Scene.sphere_radii must be > 0")
        if self.room is not None:
            lo, hi = (np.asarray(c, dtype=np.float64).reshape(3) for c in self.room)
            if np.any(hi <= lo):
                raise ValueError(f"Scene.room needs lo < hi on every axis, got lo={lo}, hi={hi}")
            set_("room", (lo, hi))
        w = np.asarray(self.waves, dtype=np.float64).reshape(3, 3)
        set_("waves", w / np.linalg.norm(w, axis=1, keepdims=True))
        set_("wave_phase", np.asarray(self.wave_phase, dtype=np.float64).reshape(3))
        if self.light is not None:
            light = np.asarray(self.light, dtype=np.float64)
            set_("light", light.reshape(3) if light.size == 3 and light.ndim < 2 else light.reshape(-1, 3))
            n_l = 1 if self.light.ndim == 1 else len(self.light)
            power = np.ones(n_l) if self.light_power is None else np.asarray(self.light_power, dtype=np.float64)
            if power.shape != (n_l,) or not np.all(np.isfinite(power)) or np.any(power < 0):
                raise ValueError(f"Scene.light_power must be {n_l} non-negative numbers, got {self.light_power!r}")
            set_("light_power", power)
        tint = tuple(float(x) for x in np.asarray(self.tint, dtype=np.float64).reshape(3))
        if not all(math.isfinite(x) and x >= 0 for x in tint):
            raise ValueError(f"Scene.tint must be 3 non-negative numbers, got {self.tint!r}")
        set_("tint", tint)
        if self.sun is not None:
            sun = np.asarray(self.sun, dtype=np.float64).reshape(3)
            set_("sun", sun / np.linalg.norm(sun))
        n = self.n_surfaces
        if len(self.materials) != n:
            raise ValueError(f"Scene needs {n} materials (one per surface), got {len(self.materials)}")
        if self.room is None and self.ground_y is None and self.sky_radius is None and n == 0:
            raise ValueError("Scene has no surfaces")

    # -------------------------------------------------------------- layout
    @property
    def n_room(self) -> int:
        return 6 if self.room is not None else 0

    @property
    def n_surfaces(self) -> int:
        """Number of surface ids (room faces + boxes + spheres + ground + sky)."""
        return (
            self.n_room
            + len(self.box_yaw)
            + len(self.sphere_radii)
            + (self.ground_y is not None)
            + (self.sky_radius is not None)
        )

    def _offsets(self) -> Dict[str, int]:
        o = {"room": 0, "box": self.n_room}
        o["sphere"] = o["box"] + len(self.box_yaw)
        o["ground"] = o["sphere"] + len(self.sphere_radii)
        o["sky"] = o["ground"] + (self.ground_y is not None)
        return o

    def surface_kinds(self) -> np.ndarray:
        """Kind code of every surface id (0 room, 1 box, 2 sphere, 3 ground, 4 sky)."""
        kinds = [_ROOM] * self.n_room + [_BOX] * len(self.box_yaw) + [_SPHERE] * len(self.sphere_radii)
        kinds += [_GROUND] * (self.ground_y is not None) + [_SKY] * (self.sky_radius is not None)
        return np.asarray(kinds, dtype=np.int16)

    # ------------------------------------------------------------ geometry
    def signed_distance(self, points: Any) -> np.ndarray:
        """Exact distance from free-space points to the nearest surface (negative inside solids).

        Free space is the inside of the room / below the sky / above the ground,
        outside every box and sphere.  For points in free space the value is the
        Euclidean distance to the nearest surface, so sphere tracing with it
        converges to the first hit of a ray (an independent check of the renderer).

        Args:
            points: ``(..., 3)`` world points.

        Returns:
            ``(...)`` float64 distances.
        """
        p = np.asarray(points, dtype=np.float64)
        d = np.full(p.shape[:-1], np.inf)
        if self.room is not None:
            lo, hi = self.room
            d = np.minimum(d, np.minimum(p - lo, hi - p).min(axis=-1))
        for c, h, yaw in zip(self.box_centres, self.box_half, self.box_yaw):
            q = np.abs(_to_local(p - c, yaw)) - h
            outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
            inside = np.minimum(q.max(axis=-1), 0.0)
            d = np.minimum(d, outside + inside)
        for c, r in zip(self.sphere_centres, self.sphere_radii):
            d = np.minimum(d, np.linalg.norm(p - c, axis=-1) - r)
        if self.ground_y is not None:
            d = np.minimum(d, self.ground_y - p[..., 1])
        if self.sky_radius is not None:
            d = np.minimum(d, self.sky_radius - np.linalg.norm(p, axis=-1))
        return d

    def intersect(self, origin: Any, dirs: Any) -> Tuple[np.ndarray, np.ndarray]:
        """First hit of rays from ``origin`` along unit ``dirs`` (M, 3).

        Returns:
            ``(t, surface_id)``: distances (float32, ``inf`` for no hit) and
            surface ids (int16, -1 for no hit).
        """
        o = np.asarray(origin, dtype=np.float64).reshape(3)
        d = np.asarray(dirs, dtype=np.float32).reshape(-1, 3)
        return _intersect(self, o, d)


def _to_local(v: np.ndarray, yaw: float) -> np.ndarray:
    """World vector(s) -> frame of an object turned by ``yaw`` about +y (``R_y(-yaw) v``)."""
    c, s = math.cos(yaw), math.sin(yaw)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([c * x - s * z, y, s * x + c * z], axis=-1)


def _to_world(v: np.ndarray, yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([c * x + s * z, y, -s * x + c * z], axis=-1)


class _Hits:
    """The nearest hit so far of every ray: distance ``t`` (inf: none) and surface id (-1: none)."""

    def __init__(self, m: int) -> None:
        self.t = np.full(m, np.inf, dtype=np.float32)
        self.sid = np.full(m, -1, dtype=np.int16)

    def update(self, t: np.ndarray, ids: Any) -> None:
        """Keep ``t`` (one per ray) where it is nearer; ``ids``: one surface id or one per ray."""
        better = t < self.t
        np.copyto(self.t, t, where=better)
        if np.isscalar(ids):
            self.sid[better] = ids
        else:
            self.sid[better] = ids[better]

    def update_rows(self, rows: np.ndarray, t: np.ndarray, sid: int) -> None:
        """Keep ``t`` (one per ray of ``rows``) where it is nearer."""
        better = t < self.t[rows]
        r = rows[better]
        self.t[r] = t[better]
        self.sid[r] = sid


def _intersect(scene: Scene, o: np.ndarray, d: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    f32 = np.float32
    hits = _Hits(d.shape[0])
    off = scene._offsets()
    dx, dy, dz = d[:, 0], d[:, 1], d[:, 2]
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        inv = [1.0 / dx, 1.0 / dy, 1.0 / dz]
        if scene.room is not None:
            t_exit, face = _room_exit(scene.room, o, d, inv)
            hits.update(t_exit, face + np.int16(off["room"]))

        for k, (c, h, yaw) in enumerate(zip(scene.box_centres, scene.box_half, scene.box_yaw)):
            _hit_box(hits, o, d, inv, c, h, yaw, off["box"] + k)

        for k, (c, r) in enumerate(zip(scene.sphere_centres, scene.sphere_radii)):
            oc = (o - c).astype(f32)
            b = d @ oc
            cc = f32(oc @ oc - r * r)
            disc = b * b - cc
            t = -b - np.sqrt(np.maximum(disc, 0))
            ok = (disc >= 0) & (t > _EPS_T)
            hits.update(np.where(ok, t, f32(np.inf)), off["sphere"] + k)

        if scene.ground_y is not None:
            t = f32(scene.ground_y - o[1]) * inv[1]
            ok = (dy > 0) & (t > _EPS_T)
            hits.update(np.where(ok, t, f32(np.inf)), off["ground"])

        if scene.sky_radius is not None:
            oc = o.astype(f32)
            b = d @ oc
            cc = f32(oc @ oc - scene.sky_radius**2)
            t = -b + np.sqrt(np.maximum(b * b - cc, 0))
            hits.update(np.where(t > _EPS_T, t, f32(np.inf)), off["sky"])
    return hits.t, hits.sid


def _room_exit(room: Any, o: np.ndarray, d: np.ndarray, inv: List[np.ndarray]) -> Tuple[np.ndarray, np.ndarray]:
    """Where each ray leaves the room's box (inf: not ahead) and through which face (``2 axis + forward``)."""
    f32 = np.float32
    lo, hi = room
    t_exit: Optional[np.ndarray] = None
    face: Optional[np.ndarray] = None
    for a in range(3):
        t_lo = f32(lo[a] - o[a]) * inv[a]
        t_hi = f32(hi[a] - o[a]) * inv[a]
        fwd = d[:, a] > 0
        t_a = np.where(fwd, t_hi, t_lo)
        t_a = np.where(d[:, a] == 0, f32(np.inf), t_a)
        f_a = (2 * a + fwd).astype(np.int16)
        if t_exit is None or face is None:  # the first axis: both are set together
            t_exit, face = t_a, f_a
        else:
            closer = t_a < t_exit
            t_exit = np.where(closer, t_a, t_exit)
            face = np.where(closer, f_a, face)
    assert t_exit is not None and face is not None
    return np.where(t_exit > _EPS_T, t_exit, f32(np.inf)), face


def _hit_box(hits: _Hits, o: np.ndarray, d: np.ndarray, inv: List[np.ndarray], c: np.ndarray, h: np.ndarray,
             yaw: float, sid: int) -> None:
    """Slab test of the box (centre ``c``, half sizes ``h``, turned by ``yaw``) for the rays that can hit it."""
    f32 = np.float32
    m = d.shape[0]
    # bounding-sphere cone test: only rays within the cone of the box's bounding
    # sphere (seen from the camera) can hit it -- cheap culling of distant boxes
    oc = c - o
    dist = float(np.linalg.norm(oc))
    rb = float(np.linalg.norm(h)) * 1.001 + 1e-6
    sel: Any = slice(None)
    if dist > rb:
        cos_cone = math.sqrt(1.0 - (rb / dist) ** 2)
        cand = np.flatnonzero(d @ (oc / dist).astype(f32) >= f32(cos_cone - 1e-6))
        if cand.size == 0:
            return
        if cand.size < 0.6 * m:
            sel = cand
    ds = d[sel]
    ol = _to_local((o - c)[None], yaw)[0]
    cy, sy = f32(math.cos(yaw)), f32(math.sin(yaw))
    lx = cy * ds[:, 0] - sy * ds[:, 2]
    lz = sy * ds[:, 0] + cy * ds[:, 2]
    linv = [1.0 / lx, inv[1][sel], 1.0 / lz]
    n_sel = ds.shape[0]
    t_near = np.full(n_sel, -np.inf, dtype=f32)
    t_far = np.full(n_sel, np.inf, dtype=f32)
    for a in range(3):
        t1 = f32(-h[a] - ol[a]) * linv[a]
        t2 = f32(h[a] - ol[a]) * linv[a]
        np.maximum(t_near, np.minimum(t1, t2), out=t_near)
        np.minimum(t_far, np.maximum(t1, t2), out=t_far)
    hit = (t_near <= t_far) & (t_near > _EPS_T)
    t_box = np.where(hit, t_near, f32(np.inf))
    if isinstance(sel, slice):
        hits.update(t_box, sid)
    else:
        hits.update_rows(sel, t_box, sid)
