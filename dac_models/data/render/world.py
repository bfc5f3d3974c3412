"""The indoor world: rooms and furniture of realistic metric size, built from analytic boxes.

A room is 3-8 m wide and deep with a 2.4-3.2 m ceiling; it may be L-shaped (a solid block
fills one corner) or split into two rooms by a partition wall with a door opening.  Walls
carry doors and windows; furniture of real sizes stands on the floor (tables ~0.75 m,
chairs with 0.45 m seats, shelves, beds, sofas, cabinets, stairs with ~0.18 m risers).
Every surface draws its texture from a named family (:data:`~.scene.PATTERNS`) with a
metric scale drawn from the range of the real material (about 3x wide), so texture size is
a cue but does not settle the distance alone: object and room sizes, camera height and the
perspective of the floor do the rest.

Texture and furniture families are named so that one of each can be held out of
training: ``sample_indoor_scene(rng, textures=..., furniture=...)`` draws only from the
given families.  Everything is deterministic from the generator.

This module draws world version 2 (the default of every sampler, so that test sets, demo
scenes and view caches keep what they rendered); :mod:`.world3` builds version 3 from the
same parts.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .scene import PATTERNS, Material, Scene

__all__ = ["TEXTURE_FAMILIES", "FURNITURE_FAMILIES", "WORLD_VERSION", "WORLD_VERSIONS", "sample_indoor_scene"]

#: bumped whenever the same seed would draw another indoor scene or pose (view caches record it).
#: 1: first version (commit 0d2819c); 2: texture scales of real materials, views frame >= 1 m (this
#: module, the default of every sampler); 3: the generalisation world (:mod:`.world3`, :mod:`.street`:
#: texture periods 2 cm - 2 m, more texture families, randomised light, camera heights of people and
#: robots, the street world).  Version 1 is no longer reproducible; 2 and 3 are (``world_version=``).
WORLD_VERSION = 3
#: world versions a sampler can draw (``render_view(..., world_version=...)``).
WORLD_VERSIONS: Tuple[int, ...] = (2, 3)

#: texture family names of world version 2 (:data:`~.scene.PATTERNS` has those of version 3 as well).
TEXTURE_FAMILIES: Tuple[str, ...] = ("plain", "checker", "stripes", "waves", "bricks", "tiles", "planks")

# metric scale range (metres) per texture family: brick length, tile side, plank width, ...
# (the ranges of real materials, each about 3x wide: a cue, but not one that settles the distance alone)
_SCALE = {"plain": (0.5, 0.5), "checker": (0.2, 0.6), "stripes": (0.05, 0.4), "waves": (0.3, 1.5),
          "bricks": (0.2, 0.3), "tiles": (0.2, 0.6), "planks": (0.1, 0.2)}
_WALL = ("plain", "stripes", "checker", "waves", "bricks", "tiles", "planks")
_FLOOR = ("checker", "waves", "tiles", "planks", "bricks", "plain")
_FURN = ("plain", "planks", "checker", "stripes", "waves", "tiles", "bricks")

Box = Tuple[Tuple[float, float, float], Tuple[float, float, float]]  # (centre, half) in the object frame


def _rng(rng: Any) -> np.random.Generator:
    if isinstance(rng, np.random.Generator):
        return rng
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return np.random.default_rng(int(rng))
    raise TypeError(f"rng must be a numpy Generator or an integer seed, got {rng!r}")


def _material(g: np.random.Generator, families: Sequence[str], light: bool = False) -> Material:
    fam = str(g.choice(list(families)))
    lo, hi = _SCALE[fam]
    scale = float(math.exp(g.uniform(math.log(lo), math.log(hi)))) if hi > lo else lo
    a = g.uniform(0.45, 0.95, 3) if light else g.uniform(0.1, 0.95, 3)
    if g.uniform() < 0.5:  # desaturated (greys, beiges) as often as coloured
        a = a.mean() + (a - a.mean()) * g.uniform(0.1, 0.4)
    b = np.clip(a * g.uniform(0.35, 0.8) + g.uniform(-0.08, 0.08, 3), 0, 1)
    if g.uniform() < 0.3:
        b = np.clip(a + g.uniform(0.15, 0.4), 0, 1)  # light grout / mortar
    return Material(colour_a=tuple(float(x) for x in a), colour_b=tuple(float(x) for x in b),  # type: ignore[arg-type]
                    pattern=PATTERNS[fam], scale=scale, axis=int(g.choice([0, 1, 2])))


def _pool(wanted: Sequence[str], allowed: Sequence[str]) -> List[str]:
    pool = [f for f in wanted if f in allowed]
    return pool or list(allowed)


# ------------------------------------------------------------- furniture
# each maker returns (boxes in the object frame: floor at y = 0, y down, front towards +z;
# footprint half extents (x, z)); ``g`` draws the sizes.
def _table(g: np.random.Generator) -> Tuple[List[Box], Tuple[float, float]]:
    L, W, H, t = g.uniform(0.8, 1.8), g.uniform(0.6, 1.0), g.uniform(0.72, 0.78), g.uniform(0.03, 0.05)
    boxes: List[Box] = [((0, -(H - t / 2), 0), (L / 2, t / 2, W / 2))]
    for sx in (-1, 1):
        for sz in (-1, 1):
            boxes.append(((sx * (L / 2 - 0.06), -(H - t) / 2, sz * (W / 2 - 0.06)), (0.025, (H - t) / 2, 0.025)))
    return boxes, (L / 2, W / 2)


def _chair(g: np.random.Generator) -> Tuple[List[Box], Tuple[float, float]]:
    S, sh, top, t = g.uniform(0.4, 0.5), g.uniform(0.43, 0.48), g.uniform(0.82, 1.0), 0.04
    boxes: List[Box] = [((0, -(sh - t / 2), 0), (S / 2, t / 2, S / 2)),
                        ((0, -(sh + top) / 2, -S / 2 + 0.015), (S / 2, (top - sh) / 2, 0.015))]
    for sx in (-1, 1):
        for sz in (-1, 1):
            boxes.append(((sx * (S / 2 - 0.03), -(sh - t) / 2, sz * (S / 2 - 0.03)), (0.02, (sh - t) / 2, 0.02)))
    return boxes, (S / 2, S / 2)


def _shelf(g: np.random.Generator) -> Tuple[List[Box], Tuple[float, float]]:
    W, D, H = g.uniform(0.6, 1.2), g.uniform(0.28, 0.4), g.uniform(1.2, 2.1)
    t = 0.02
    boxes: List[Box] = [((sx * (W / 2 - t / 2), -H / 2, 0), (t / 2, H / 2, D / 2)) for sx in (-1, 1)]
    boxes.append(((0, -H / 2, -D / 2 + 0.005), (W / 2, H / 2, 0.005)))  # back panel
    n = max(2, int(round(H / g.uniform(0.3, 0.4))))
    for k in range(n + 1):
        y = -(t / 2 + k * (H - t) / n)
        boxes.append(((0, y, 0), (W / 2 - t, t / 2, D / 2)))
    return boxes, (W / 2, D / 2)


def _bed(g: np.random.Generator) -> Tuple[List[Box], Tuple[float, float]]:
    W, L = g.uniform(0.9, 1.8), g.uniform(1.9, 2.1)
    fh, mh, hb = g.uniform(0.25, 0.35), g.uniform(0.18, 0.25), g.uniform(0.9, 1.2)
    boxes: List[Box] = [((0, -fh / 2, 0), (W / 2, fh / 2, L / 2)),
                        ((0, -(fh + mh / 2), 0.02), (W / 2 - 0.03, mh / 2, L / 2 - 0.06)),
                        ((0, -hb / 2, -L / 2 + 0.03), (W / 2 + 0.02, hb / 2, 0.03))]
    pw = min(0.6, W / 2 - 0.08)
    for sx in ((-1, 1) if W > 1.3 else (0,)):
        boxes.append(((sx * (pw / 2 + 0.04), -(fh + mh + 0.06), -L / 2 + 0.3), (pw / 2, 0.06, 0.18)))
    return boxes, (W / 2 + 0.02, L / 2)


def _sofa(g: np.random.Generator) -> Tuple[List[Box], Tuple[float, float]]:
    W, D = g.uniform(1.5, 2.4), g.uniform(0.8, 0.95)
    sh, bh, ah = g.uniform(0.4, 0.46), g.uniform(0.75, 0.9), g.uniform(0.55, 0.65)
    bt, aw = g.uniform(0.18, 0.25), g.uniform(0.15, 0.22)
    boxes: List[Box] = [((0, -sh / 2, bt / 2), (W / 2 - aw, sh / 2, D / 2 - bt / 2)),
                        ((0, -bh / 2, -D / 2 + bt / 2), (W / 2, bh / 2, bt / 2))]
    for sx in (-1, 1):
        boxes.append(((sx * (W / 2 - aw / 2), -ah / 2, bt / 2), (aw / 2, ah / 2, D / 2 - bt / 2)))
    return boxes, (W / 2, D / 2)


def _cabinet(g: np.random.Generator) -> Tuple[List[Box], Tuple[float, float]]:
    W, D, H = g.uniform(0.5, 1.4), g.uniform(0.4, 0.6), g.uniform(0.75, 0.95)
    boxes: List[Box] = [((0, -(H - 0.02) / 2, 0), (W / 2, (H - 0.02) / 2, D / 2)),
                        ((0, -(H - 0.01), 0.01), (W / 2 + 0.01, 0.01, D / 2 + 0.01))]
    return boxes, (W / 2 + 0.01, D / 2 + 0.01)


def _stairs(g: np.random.Generator, max_height: float = 2.0) -> Tuple[List[Box], Tuple[float, float]]:
    W, rise, run = g.uniform(0.8, 1.1), g.uniform(0.16, 0.19), g.uniform(0.25, 0.3)
    n = int(min(float(g.integers(4, 13)), max_height // rise))
    L = n * run
    boxes: List[Box] = []
    for k in range(n):  # solid steps; the highest one against the wall (object back, -z)
        h = (n - k) * rise
        boxes.append(((0, -h / 2, -L / 2 + (k + 0.5) * run), (W / 2, h / 2, run / 2)))
    return boxes, (W / 2, L / 2)


FURNITURE: Dict[str, Tuple[Callable[..., Tuple[List[Box], Tuple[float, float]]], bool]] = {
    # name: (maker, stands against a wall)
    "table": (_table, False), "chair": (_chair, False), "shelf": (_shelf, True), "bed": (_bed, True),
    "sofa": (_sofa, True), "cabinet": (_cabinet, True), "stairs": (_stairs, True),
}
#: furniture family names.
FURNITURE_FAMILIES: Tuple[str, ...] = tuple(FURNITURE)


# --------------------------------------------------------------- layout
class _Builder:
    """Collects boxes (world frame) with one material each, and 2-D footprints for placement."""

    def __init__(self, lo: np.ndarray, hi: np.ndarray) -> None:
        self.lo, self.hi = lo, hi
        self.centres: List[List[float]] = []
        self.halves: List[List[float]] = []
        self.yaws: List[float] = []
        self.mats: List[Material] = []
        self.rects: List[Tuple[float, float, float, float]] = []  # occupied (x0, z0, x1, z1)

    def add(self, centre: Sequence[float], half: Sequence[float], yaw: float, mat: Material) -> None:
        self.centres.append([float(v) for v in centre])
        self.halves.append([float(v) for v in half])
        self.yaws.append(float(yaw))
        self.mats.append(mat)

    def free(self, x0: float, z0: float, x1: float, z1: float, margin: float = 0.05) -> bool:
        if x0 < self.lo[0] - 1e-9 or z0 < self.lo[2] - 1e-9 or x1 > self.hi[0] + 1e-9 or z1 > self.hi[2] + 1e-9:
            return False
        return all(x1 + margin <= a0 or a1 + margin <= x0 or z1 + margin <= b0 or b1 + margin <= z0
                   for a0, b0, a1, b1 in self.rects)

    def place(self, boxes: List[Box], foot: Tuple[float, float], cx: float, cz: float, quarter: int,
              mats: Sequence[Material]) -> None:
        yaw = quarter * math.pi / 2
        c, s = math.cos(yaw), math.sin(yaw)
        for k, (bc, bh) in enumerate(boxes):
            x, y, z = bc
            # object -> world: R_y(yaw) (x, z) (the convention of scene._to_world)
            self.add([cx + c * x + s * z, y, cz - s * x + c * z], bh, yaw, mats[k % len(mats)])
        fx, fz = (foot[0], foot[1]) if quarter % 2 == 0 else (foot[1], foot[0])
        self.rects.append((cx - fx, cz - fz, cx + fx, cz + fz))


def _layout(g: np.random.Generator, b: _Builder, hgt: float, wall_mats: Sequence[Material]) -> str:
    """Optional L-shape block or partition wall with a door opening; returns the layout name."""
    lo, hi = b.lo, b.hi
    w, d = hi[0] - lo[0], hi[2] - lo[2]
    u = g.uniform()
    if u < 0.3 and min(w, d) > 4.0:  # L-shaped: a solid block fills one corner
        a, c = g.uniform(0.3, 0.5) * w, g.uniform(0.3, 0.5) * d
        sx, sz = g.choice([-1, 1]), g.choice([-1, 1])
        cx, cz = sx * (w / 2 - a / 2) + (lo[0] + hi[0]) / 2, sz * (d / 2 - c / 2) + (lo[2] + hi[2]) / 2
        b.add([cx + sx * 0.05, -hgt / 2, cz + sz * 0.05], [a / 2 + 0.05, hgt / 2 + 0.05, c / 2 + 0.05], 0.0,
              wall_mats[0])
        b.rects.append((cx - a / 2, cz - c / 2, cx + a / 2, cz + c / 2))
        return "L"
    if u < 0.6 and max(w, d) > 5.0:  # two rooms: a partition across the longer side, door gap 0.8-1.0 m
        along_x = w >= d  # the wall stands at a fixed x and runs along z
        span_lo, span_hi = (lo[2], hi[2]) if along_x else (lo[0], hi[0])
        pos = g.uniform(0.35, 0.65) * ((hi[0] - lo[0]) if along_x else (hi[2] - lo[2])) + (lo[0] if along_x else lo[2])
        th, gap, door_h = g.uniform(0.1, 0.15), g.uniform(0.8, 1.0), g.uniform(2.0, 2.1)
        g0 = g.uniform(span_lo + 0.3, span_hi - 0.3 - gap)
        segs = [(span_lo - 0.05, g0, hgt / 2, -hgt / 2), (g0 + gap, span_hi + 0.05, hgt / 2, -hgt / 2),
                (g0, g0 + gap, (hgt - door_h) / 2 + 0.02, -(hgt + door_h) / 2)]
        mat = wall_mats[1]
        for s0, s1, hy, cy in segs:
            mid, half = (s0 + s1) / 2, (s1 - s0) / 2
            if along_x:
                b.add([pos, cy, mid], [th / 2, hy + 0.02, half], 0.0, mat)
            else:
                b.add([mid, cy, pos], [half, hy + 0.02, th / 2], 0.0, mat)
        t2 = th / 2 + 0.05
        if along_x:
            b.rects += [(pos - t2, span_lo, pos + t2, g0), (pos - t2, g0 + gap, pos + t2, span_hi)]
        else:
            b.rects += [(span_lo, pos - t2, g0, pos + t2), (g0 + gap, pos - t2, span_hi, pos + t2)]
        return "two_rooms"
    return "box"


MaterialFn = Callable[..., Material]


def _wall_features(g: np.random.Generator, b: _Builder, hgt: float, textures: Sequence[str],
                   material: MaterialFn = _material) -> None:
    """Doors (panels 0.8-0.95 x 2.0-2.1 m) and windows (sill 0.8-1.0 m) on the room's walls.

    ``material(g, families, light=False)`` draws a surface's material (world versions differ there).
    """
    lo, hi = b.lo, b.hi
    for _ in range(int(g.integers(1, 5))):
        side = int(g.integers(4))  # 0: -x, 1: +x, 2: -z, 3: +z
        along_z = side < 2
        span = (lo[2], hi[2]) if along_z else (lo[0], hi[0])
        door = g.uniform() < 0.45
        wdt = g.uniform(0.8, 0.95) if door else g.uniform(0.8, 1.8)
        if span[1] - span[0] < wdt + 0.6:
            continue
        m = g.uniform(span[0] + 0.3 + wdt / 2, span[1] - 0.3 - wdt / 2)
        if door:
            y0, y1 = 0.0, g.uniform(2.0, 2.1)
            mat = material(g, _pool(("planks", "plain", "stripes"), textures))
        else:
            y0 = g.uniform(0.8, 1.0)
            y1 = min(y0 + g.uniform(1.0, 1.5), hgt - 0.2)
            mat = Material(colour_a=tuple(float(x) for x in g.uniform(0.8, 1.0, 3)),  # type: ignore[arg-type]
                           colour_b=tuple(float(x) for x in g.uniform(0.5, 0.8, 3)),  # type: ignore[arg-type]
                           pattern=PATTERNS[_pool(("waves", "plain"), textures)[0]],
                           scale=float(g.uniform(0.5, 2.0)))
        depth = 0.03
        wall = (lo[0], hi[0], lo[2], hi[2])[side]
        inward = 1.0 if side in (0, 2) else -1.0
        c_n = wall + inward * (depth / 2 - 0.01)
        centre = [c_n, -(y0 + y1) / 2, m] if along_z else [m, -(y0 + y1) / 2, c_n]
        half = [depth / 2, (y1 - y0) / 2, wdt / 2] if along_z else [wdt / 2, (y1 - y0) / 2, depth / 2]
        b.add(centre, half, 0.0, mat)
        if not door:  # sill
            sc = [c_n + inward * 0.05, -(y0 - 0.02), m] if along_z else [m, -(y0 - 0.02), c_n + inward * 0.05]
            sh = [0.07, 0.02, wdt / 2 + 0.05] if along_z else [wdt / 2 + 0.05, 0.02, 0.07]
            b.add(sc, sh, 0.0, material(g, _pool(("plain",), textures), light=True))
        elif door:  # keep the floor in front of doors clear
            x0, x1 = (wall, wall + inward * 0.9) if along_z else (m - wdt / 2, m + wdt / 2)
            z0, z1 = (m - wdt / 2, m + wdt / 2) if along_z else (wall, wall + inward * 0.9)
            b.rects.append((min(x0, x1), min(z0, z1), max(x0, x1), max(z0, z1)))


def _furnish(g: np.random.Generator, b: _Builder, hgt: float, furniture: Sequence[str],
             textures: Sequence[str], n_items: Tuple[int, int], material: MaterialFn = _material,
             table: Optional[Dict[str, Tuple[Callable[..., Tuple[List[Box], Tuple[float, float]]], bool]]] = None
             ) -> None:
    """Place ``n_items`` pieces drawn from ``furniture`` (names of ``table``, default :data:`FURNITURE`)."""
    lo, hi = b.lo, b.hi
    table = FURNITURE if table is None else table
    for _ in range(int(g.integers(n_items[0], n_items[1] + 1))):
        name = str(g.choice(list(furniture)))
        maker, at_wall = table[name]
        boxes, foot = maker(g, max_height=hgt - 0.4) if name == "stairs" else maker(g)
        mats = [material(g, textures)]
        if g.uniform() < 0.5:
            mats.append(material(g, textures))
        for _try in range(12):
            if at_wall:  # back against a random wall, facing the room
                side = int(g.integers(4))
                quarter = (1, 3, 0, 2)[side]  # object -z (back) towards the wall
                fx, fz = (foot[0], foot[1]) if quarter % 2 == 0 else (foot[1], foot[0])
                back = foot[1] + 0.01
                if (hi[2] - lo[2] < 2 * fz) if side < 2 else (hi[0] - lo[0] < 2 * fx):
                    continue  # wider than this wall (world 3's wardrobes and counters in a narrow room): another
                    # side -- only where the draw below would have failed, so every scene that rendered still does
                if side == 0:
                    cx, cz = lo[0] + back, g.uniform(lo[2] + fz, hi[2] - fz)
                elif side == 1:
                    cx, cz = hi[0] - back, g.uniform(lo[2] + fz, hi[2] - fz)
                elif side == 2:
                    cx, cz = g.uniform(lo[0] + fx, hi[0] - fx), lo[2] + back
                else:
                    cx, cz = g.uniform(lo[0] + fx, hi[0] - fx), hi[2] - back
            else:
                quarter = int(g.integers(4))
                fx, fz = (foot[0], foot[1]) if quarter % 2 == 0 else (foot[1], foot[0])
                if hi[0] - lo[0] <= 2 * fx or hi[2] - lo[2] <= 2 * fz:
                    break
                cx, cz = g.uniform(lo[0] + fx, hi[0] - fx), g.uniform(lo[2] + fz, hi[2] - fz)
            if b.free(cx - fx, cz - fz, cx + fx, cz + fz):
                b.place(boxes, foot, cx, cz, quarter, mats)
                break


def sample_indoor_scene(
    rng: Any,
    textures: Optional[Sequence[str]] = None,
    furniture: Optional[Sequence[str]] = None,
    n_items: Tuple[int, int] = (4, 12),
    room_size: Tuple[float, float] = (3.0, 8.0),
    room_height: Tuple[float, float] = (2.4, 3.2),
    n_lights: Tuple[int, int] = (1, 3),
) -> Scene:
    """A random room (box, L-shaped or two rooms) with doors, windows and furniture.

    Args:
        rng: ``numpy.random.Generator`` or integer seed.
        textures: texture families every surface draws from (default: all of
            :data:`TEXTURE_FAMILIES`); pass a subset to hold families out.
        furniture: furniture families to place (default: all of :data:`FURNITURE_FAMILIES`).
        n_items: inclusive range of the number of furniture pieces attempted.
        room_size: range of the room's width and depth (metres).
        room_height: range of the ceiling height (metres).
        n_lights: inclusive range of the number of ceiling lights.

    Returns:
        An indoor :class:`Scene` (floor at y = 0, centred on x = z = 0).
    """
    g = _rng(rng)
    tex = _families(textures, TEXTURE_FAMILIES, "texture")
    furn = _families(furniture, FURNITURE_FAMILIES, "furniture")
    w, d = g.uniform(*room_size, size=2)
    hgt = g.uniform(*room_height)
    lo, hi = np.array([-w / 2, -hgt, -d / 2]), np.array([w / 2, 0.0, d / 2])
    wall_x = _material(g, _pool(_WALL, tex), light=True)
    wall_z = wall_x if g.uniform() < 0.6 else _material(g, _pool(_WALL, tex), light=True)
    floor = _material(g, _pool(_FLOOR, tex))
    ceiling = _material(g, _pool(("plain", "waves", "tiles"), tex), light=True)
    b = _Builder(lo, hi)
    layout = _layout(g, b, hgt, [_material(g, _pool(_WALL, tex), light=True), wall_x])
    _wall_features(g, b, hgt, tex)
    _furnish(g, b, hgt, furn, _pool(_FURN, tex), n_items)
    n_l = int(g.integers(n_lights[0], n_lights[1] + 1))
    lights = np.stack([g.uniform(lo[0] + 0.5, hi[0] - 0.5, n_l), np.full(n_l, -hgt + 0.15),
                       g.uniform(lo[2] + 0.5, hi[2] - 0.5, n_l)], axis=1)
    waves = g.normal(size=(3, 3))
    warm = g.uniform(-0.12, 0.12)
    exposure = g.uniform(0.8, 1.25)
    return Scene(
        kind="indoor", room=(lo, hi),
        box_centres=np.array(b.centres).reshape(-1, 3), box_half=np.array(b.halves).reshape(-1, 3),
        box_yaw=np.array(b.yaws),
        materials=(wall_x, wall_x, ceiling, floor, wall_z, wall_z, *b.mats),
        light=lights, light_power=g.uniform(0.6, 1.2, n_l) / math.sqrt(n_l),
        tint=(exposure * (1 + warm), exposure, exposure * (1 - warm)),
        ambient=float(g.uniform(0.2, 0.45)),
        waves=waves / np.linalg.norm(waves, axis=1, keepdims=True), wave_phase=g.uniform(0, 2 * math.pi, 3),
        depth_cap=80.0, layout=layout,
    )


def _families(chosen: Optional[Sequence[str]], known: Sequence[str], what: str) -> List[str]:
    if chosen is None:
        return list(known)
    if isinstance(chosen, str):
        chosen = [chosen]
    out = [str(c) for c in chosen]
    bad = [c for c in out if c not in known]
    if bad or not out:
        raise ValueError(f"{what} families must be a non-empty subset of {list(known)}, got {list(chosen)!r}")
    return out
