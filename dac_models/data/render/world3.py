"""World version 3, indoors: the generalisation world (texture scale taken away as a cue).

It is built from the parts of :mod:`.world` (rooms, L-shapes and partitions with doors,
windows, furniture of real sizes) and changes what a network could learn as a shortcut:

* **texture periods** are drawn per surface, log-uniformly over 2 cm - 2 m, whatever the
  family (version 2 kept each family to the ~3x range of the real material), so the size of
  a texture says nothing about its distance;
* **more texture families**: the five of version 3 (``noise``, ``dots``, ``grid``,
  ``marble``, ``parquet``) beside the seven of version 2 (:data:`TEXTURE_FAMILIES_V3`);
* **light and exposure**: 1-4 lights of varied colour and power, ambient 0.1-0.5, exposure
  log-uniform over 0.55-1.7;
* **the metric cues are kept and made stronger**: ceilings 2.3-3.5 m, rooms 3-9 m, more
  furniture families of real sizes (:data:`FURNITURE_FAMILIES_V3` adds wardrobes, desks and
  kitchen counters with wall cabinets), camera heights of people and robots
  (:func:`draw_camera_height`), and every view sees the floor or the ceiling
  (:func:`sees_floor_or_ceiling`).

Everything is deterministic from the generator.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .scene import PATTERNS, Material, Scene
from .world import (
    _FLOOR,
    _FURN,
    _WALL,
    FURNITURE,
    Box,
    _Builder,
    _families,
    _furnish,
    _layout,
    _pool,
    _rng,
    _wall_features,
)

__all__ = ["TEXTURE_FAMILIES_V3", "FURNITURE_FAMILIES_V3", "TEXTURE_PERIOD_RANGE", "CAMERA_HEIGHT_RANGE",
           "sample_indoor_scene_v3", "draw_camera_height", "sees_floor_or_ceiling"]

#: texture families of world version 3 (every entry of :data:`~.scene.PATTERNS`).
TEXTURE_FAMILIES_V3: Tuple[str, ...] = tuple(PATTERNS)
#: range of a surface's texture period in version 3 (metres), drawn log-uniformly per surface.
TEXTURE_PERIOD_RANGE: Tuple[float, float] = (0.02, 2.0)
#: camera heights above the floor / ground in version 3 (metres).
CAMERA_HEIGHT_RANGE: Tuple[float, float] = (0.3, 2.0)

_NEW = ("noise", "dots", "grid", "marble", "parquet")
_WALL3 = _WALL + _NEW
_FLOOR3 = _FLOOR + ("noise", "marble", "parquet", "grid")
_FURN3 = _FURN + _NEW
_CEIL3 = ("plain", "waves", "tiles", "noise", "grid", "dots")


def _material_v3(g: np.random.Generator, families: Sequence[str], light: bool = False) -> Material:
    """A material whose period is log-uniform over :data:`TEXTURE_PERIOD_RANGE`, any family."""
    fam = str(g.choice(list(families)))
    lo, hi = TEXTURE_PERIOD_RANGE
    scale = float(math.exp(g.uniform(math.log(lo), math.log(hi))))
    a = g.uniform(0.4, 0.95, 3) if light else g.uniform(0.05, 0.95, 3)
    if g.uniform() < 0.5:  # desaturated as often as coloured
        a = a.mean() + (a - a.mean()) * g.uniform(0.1, 0.4)
    contrast = g.uniform(0.2, 0.85)
    b = np.clip(a * contrast + g.uniform(-0.1, 0.1, 3), 0, 1)
    if g.uniform() < 0.3:
        b = np.clip(a + g.uniform(0.1, 0.45), 0, 1)
    return Material(colour_a=tuple(float(x) for x in a), colour_b=tuple(float(x) for x in b),  # type: ignore[arg-type]
                    pattern=PATTERNS[fam], scale=scale, axis=int(g.choice([0, 1, 2])))


# ------------------------------------------------------------- new furniture (object frame as in .world)
def _wardrobe(g: np.random.Generator) -> Tuple[List[Box], Tuple[float, float]]:
    W, D, H = g.uniform(0.9, 2.0), g.uniform(0.55, 0.65), g.uniform(1.9, 2.3)
    boxes: List[Box] = [((0, -H / 2, 0), (W / 2, H / 2, D / 2))]
    n = max(2, int(round(W / 0.5)))
    for k in range(n):  # door panels proud of the carcass by 1 cm, 4 mm gaps
        x = -W / 2 + (k + 0.5) * W / n
        boxes.append(((x, -H / 2, D / 2 + 0.005), (W / (2 * n) - 0.004, H / 2 - 0.05, 0.005)))
    return boxes, (W / 2, D / 2 + 0.01)


def _desk(g: np.random.Generator) -> Tuple[List[Box], Tuple[float, float]]:
    L, W, H, t = g.uniform(1.0, 1.6), g.uniform(0.6, 0.8), g.uniform(0.72, 0.76), 0.03
    boxes: List[Box] = [((0, -(H - t / 2), 0), (L / 2, t / 2, W / 2)),
                        ((L / 2 - 0.22, -(H - t) / 2, 0), (0.2, (H - t) / 2, W / 2 - 0.02)),  # drawer block
                        ((-(L / 2 - 0.03), -(H - t) / 2, 0), (0.02, (H - t) / 2, W / 2 - 0.02))]
    if g.uniform() < 0.6:  # a monitor: 0.5-0.7 m wide, 0.3-0.4 m high, on a stand
        mw, mh = g.uniform(0.5, 0.7), g.uniform(0.3, 0.4)
        boxes.append(((0, -(H + 0.12 + mh / 2), -W / 2 + 0.15), (mw / 2, mh / 2, 0.02)))
        boxes.append(((0, -(H + 0.06), -W / 2 + 0.15), (0.03, 0.06, 0.03)))
    return boxes, (L / 2, W / 2)


def _counter(g: np.random.Generator) -> Tuple[List[Box], Tuple[float, float]]:
    L, D, H = g.uniform(1.5, 3.0), g.uniform(0.58, 0.65), g.uniform(0.88, 0.92)
    boxes: List[Box] = [((0, -(H - 0.02) / 2, 0), (L / 2, (H - 0.02) / 2, D / 2)),
                        ((0, -(H - 0.02), 0.01), (L / 2 + 0.01, 0.02, D / 2 + 0.01))]  # worktop
    if g.uniform() < 0.7:  # wall cabinets 1.45-1.55 m above the floor, 0.35 m deep
        y0, hh = g.uniform(1.45, 1.55), g.uniform(0.6, 0.75)
        boxes.append(((0, -(y0 + hh / 2), -D / 2 + 0.175), (L / 2, hh / 2, 0.175)))
    return boxes, (L / 2 + 0.01, D / 2 + 0.01)


FURNITURE_V3: Dict[str, Tuple[Callable[..., Tuple[List[Box], Tuple[float, float]]], bool]] = {
    **FURNITURE, "wardrobe": (_wardrobe, True), "desk": (_desk, False), "counter": (_counter, True),
}
#: furniture families of world version 3 (those of version 2 plus wardrobe, desk, counter).
FURNITURE_FAMILIES_V3: Tuple[str, ...] = tuple(FURNITURE_V3)


def sample_indoor_scene_v3(
    rng: Any,
    textures: Optional[Sequence[str]] = None,
    furniture: Optional[Sequence[str]] = None,
    n_items: Tuple[int, int] = (5, 14),
    room_size: Tuple[float, float] = (3.0, 9.0),
    room_height: Tuple[float, float] = (2.3, 3.5),
    n_lights: Tuple[int, int] = (1, 4),
) -> Scene:
    """A random room of world version 3 (see the module notes).

    Args:
        rng: ``numpy.random.Generator`` or integer seed.
        textures: texture families (default all of :data:`TEXTURE_FAMILIES_V3`).
        furniture: furniture families (default all of :data:`FURNITURE_FAMILIES_V3`).
        n_items: inclusive range of the number of furniture pieces attempted.
        room_size: range of the room's width and depth (metres).
        room_height: range of the ceiling height (metres).
        n_lights: inclusive range of the number of ceiling lights.

    Returns:
        An indoor :class:`Scene` (floor at y = 0, centred on x = z = 0), ``layout`` ``box``,
        ``L`` or ``two_rooms``.
    """
    g = _rng(rng)
    tex = _families(textures, TEXTURE_FAMILIES_V3, "texture")
    furn = _families(furniture, FURNITURE_FAMILIES_V3, "furniture")
    w, d = g.uniform(*room_size, size=2)
    hgt = g.uniform(*room_height)
    lo, hi = np.array([-w / 2, -hgt, -d / 2]), np.array([w / 2, 0.0, d / 2])
    m = _material_v3
    wall_x = m(g, _pool(_WALL3, tex), light=True)
    wall_z = wall_x if g.uniform() < 0.5 else m(g, _pool(_WALL3, tex), light=True)
    floor = m(g, _pool(_FLOOR3, tex))
    ceiling = m(g, _pool(_CEIL3, tex), light=True)
    b = _Builder(lo, hi)
    layout = _layout(g, b, hgt, [m(g, _pool(_WALL3, tex), light=True), wall_x])
    _wall_features(g, b, hgt, tex, material=m)
    _furnish(g, b, hgt, furn, _pool(_FURN3, tex), n_items, material=m, table=FURNITURE_V3)
    n_l = int(g.integers(n_lights[0], n_lights[1] + 1))
    lights = np.stack([g.uniform(lo[0] + 0.4, hi[0] - 0.4, n_l), np.full(n_l, -hgt + 0.15),
                       g.uniform(lo[2] + 0.4, hi[2] - 0.4, n_l)], axis=1)
    waves = g.normal(size=(3, 3))
    warm = g.uniform(-0.2, 0.2)
    exposure = math.exp(g.uniform(math.log(0.55), math.log(1.7)))
    return Scene(
        kind="indoor", room=(lo, hi),
        box_centres=np.array(b.centres).reshape(-1, 3), box_half=np.array(b.halves).reshape(-1, 3),
        box_yaw=np.array(b.yaws),
        materials=(wall_x, wall_x, ceiling, floor, wall_z, wall_z, *b.mats),
        light=lights, light_power=g.uniform(0.3, 1.6, n_l) / math.sqrt(n_l),
        tint=(exposure * (1 + warm), exposure, exposure * (1 - warm)),
        ambient=float(g.uniform(0.1, 0.5)),
        waves=waves / np.linalg.norm(waves, axis=1, keepdims=True), wave_phase=g.uniform(0, 2 * math.pi, 3),
        depth_cap=80.0, layout=layout,
    )


def draw_camera_height(g: np.random.Generator, kind: str = "indoor") -> float:
    """A camera height (metres) from the mixture of world version 3, in :data:`CAMERA_HEIGHT_RANGE`.

    Indoors: 45 % hand-held / head height (normal, 1.55 +- 0.12 m), 30 % robot height
    (0.45 +- 0.12 m), 25 % uniform over the range. Outdoors: 40 % car roof (1.65 +- 0.08 m,
    the KITTI rig), 35 % person (1.55 +- 0.12 m), 25 % robot / low mount (uniform 0.3-1.0 m).
    """
    lo, hi = CAMERA_HEIGHT_RANGE
    u = g.uniform()
    if kind == "indoor":
        h = g.normal(1.55, 0.12) if u < 0.45 else g.normal(0.45, 0.12) if u < 0.75 else g.uniform(lo, hi)
    else:
        h = g.normal(1.65, 0.08) if u < 0.4 else g.normal(1.55, 0.12) if u < 0.75 else g.uniform(lo, 1.0)
    return float(min(max(h, lo), hi))


def sees_floor_or_ceiling(scene: Scene, position: np.ndarray, R_world_from_cam: np.ndarray,
                          off_axis: float = math.radians(20.0)) -> bool:
    """Whether the ray ``off_axis`` below or above the optical axis hits the floor or the ceiling.

    The room's ceiling and floor are surfaces 2 and 3 of an indoor :class:`Scene`.
    """
    c, s = math.cos(off_axis), math.sin(off_axis)
    rays = np.array([[0.0, s, c], [0.0, -s, c]]) @ np.asarray(R_world_from_cam).T  # camera y is down
    _, sid = scene.intersect(position, rays)
    return bool(np.any((sid == 2) | (sid == 3)))
