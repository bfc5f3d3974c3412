"""World version 3, outdoors: streets of real sizes for the outdoor model and its test sets.

A straight street runs along the world z axis: a road 6-14 m wide (the ground plane) with
dashed centre markings, raised sidewalks (0.12-0.18 m curbs, 1.5-4 m wide) on both sides,
buildings of 4-30 m fronting the sidewalks (gaps between them, sometimes a cross street),
cars of real sizes (4.1-4.9 m long, 1.7-1.9 m wide, 1.4-1.6 m high) parked at the curbs
and driving in the lanes, street-light poles, and trees (trunk and crown).  The sky is a
dome whose pixels are invalid, as a lidar returns nothing there.  Texture periods follow
world version 3 (log-uniform 2 cm - 2 m per surface); sun elevation, ambient light and
exposure are drawn per scene.

Boxes 0 and 1 of every street scene are the two sidewalks (the camera sampler reads the road
and sidewalk extents from them).  Everything is deterministic from the generator.
"""

from __future__ import annotations

import math
from typing import Any, List, Optional, Sequence, Tuple

import numpy as np

from .raster import Pose
from .scene import PATTERNS, Material, Scene
from .world import _families, _pool, _rng
from .world3 import TEXTURE_FAMILIES_V3, _material_v3, draw_camera_height

__all__ = ["sample_street_scene", "sample_street_pose", "STREET_DEPTH_CAP"]

#: depth cap of street samples (metres): the KITTI protocol's 80 m.
STREET_DEPTH_CAP = 80.0
_HALF_LENGTH = 150.0  # the street runs over z in [-150, 150] m


class _Boxes:
    def __init__(self) -> None:
        self.c: List[List[float]] = []
        self.h: List[List[float]] = []
        self.yaw: List[float] = []
        self.mats: List[Material] = []

    def add(self, c: Sequence[float], h: Sequence[float], mat: Material, yaw: float = 0.0) -> None:
        self.c.append([float(v) for v in c])
        self.h.append([float(v) for v in h])
        self.yaw.append(float(yaw))
        self.mats.append(mat)


def _plain(g: np.random.Generator, lo: float, hi: float) -> Material:
    c = g.uniform(lo, hi) * (1 + g.uniform(-0.08, 0.08, 3))
    return Material(colour_a=tuple(float(x) for x in np.clip(c, 0, 1)))  # type: ignore[arg-type]


def _buildings(g: np.random.Generator, bx: _Boxes, edge: float, side: int, tex: Sequence[str],
               cross: Optional[Tuple[float, float]]) -> None:
    """Buildings fronting the sidewalk at ``x = side * edge``, along the street."""
    z = -_HALF_LENGTH
    while z < _HALF_LENGTH:
        width = g.uniform(6.0, 25.0)
        if cross is not None and z + width > cross[0] and z < cross[1]:
            z = cross[1] + 1.0  # the cross street stays open
            continue
        if g.uniform() < 0.85:
            depth, height = g.uniform(8.0, 20.0), g.uniform(4.0, 30.0)
            setback = g.uniform(0.0, 3.0) if g.uniform() < 0.3 else 0.0
            cx = side * (edge + setback + depth / 2)
            bx.add([cx, -height / 2, z + width / 2], [depth / 2, height / 2, width / 2 - 0.05],
                   _material_v3(g, _pool(("plain", "bricks", "tiles", "grid", "stripes", "noise", "checker",
                                          "marble", "waves"), tex), light=True))
        z += width + (g.uniform(0.5, 6.0) if g.uniform() < 0.3 else 0.1)


def _car(g: np.random.Generator, bx: _Boxes, x: float, z: float, yaw: float) -> None:
    L, W, H = g.uniform(4.1, 4.9), g.uniform(1.7, 1.9), g.uniform(1.4, 1.6)
    clear, body = g.uniform(0.15, 0.22), g.uniform(0.6, 0.75)
    paint = Material(colour_a=tuple(float(v) for v in g.uniform(0.05, 0.9, 3)))  # type: ignore[arg-type]
    glass = _plain(g, 0.05, 0.25)
    c, s = math.cos(yaw), math.sin(yaw)
    bx.add([x, -(clear + body / 2), z], [W / 2, body / 2, L / 2], paint, yaw)
    off = g.uniform(-0.4, 0.1)  # the cabin sits a little towards the rear
    cab_l = g.uniform(2.2, 2.8)
    bx.add([x + s * off, -(clear + body + (H - clear - body) / 2), z + c * off],
           [W / 2 - 0.1, (H - clear - body) / 2, cab_l / 2], glass, yaw)
    tyre = _plain(g, 0.03, 0.08)
    for k in (-1, 1):  # two axles: wheels seen as dark boxes under the body
        a = k * (L / 2 - 0.75)
        bx.add([x + s * a, -clear / 2 - 0.08, z + c * a], [W / 2 - 0.05, clear / 2 + 0.08, 0.32], tyre, yaw)


def _street_furniture(g: np.random.Generator, bx: _Boxes, half: float, curb: float, walk: float,
                      tex: Sequence[str]) -> Tuple[List[List[float]], List[float], List[Material]]:
    """Cars, poles, markings and trees; returns the tree crowns (spheres)."""
    crowns: List[List[float]] = []
    radii: List[float] = []
    cmats: List[Material] = []
    for side in (-1, 1):
        z = -60.0 + g.uniform(0, 8)
        while z < 60.0:  # parked cars along the curb
            if g.uniform() < 0.5:
                _car(g, bx, side * (half - 1.1), z, 0.0 if g.uniform() < 0.5 else math.pi)
            z += g.uniform(5.5, 9.0)
        pole = _plain(g, 0.3, 0.7)
        z = -60.0 + g.uniform(0, 25)
        while z < 60.0:  # street lights: 5-8 m poles with an arm over the road
            ph = g.uniform(5.0, 8.0)
            px = side * (half + 0.4)
            bx.add([px, -(curb + ph / 2), z], [0.08, ph / 2, 0.08], pole)
            bx.add([px - side * 0.8, -(curb + ph - 0.05), z], [0.8, 0.05, 0.06], pole)
            z += g.uniform(20.0, 35.0)
        z = -60.0 + g.uniform(0, 10)
        bark = _material_v3(g, _pool(("noise", "stripes", "plain"), tex))
        while z < 60.0:  # trees: trunk 2-3.5 m, crown radius 1.2-3 m
            if g.uniform() < 0.5:
                th, r = g.uniform(2.0, 3.5), g.uniform(1.2, 3.0)
                tx = side * (half + min(walk - 0.6, 1.2))
                bx.add([tx, -(curb + th / 2), z], [0.15, th / 2, 0.15], bark)
                crowns.append([tx, -(curb + th + r * 0.8), z])
                radii.append(r)
                leaf = np.array([g.uniform(0.1, 0.35), g.uniform(0.3, 0.6), g.uniform(0.05, 0.25)])
                cmats.append(Material(colour_a=tuple(float(v) for v in leaf),  # type: ignore[arg-type]
                                      colour_b=tuple(float(v) for v in leaf * 0.5),  # type: ignore[arg-type]
                                      pattern=PATTERNS["noise"], scale=float(g.uniform(0.1, 0.5))))
            z += g.uniform(8.0, 15.0)
    for _ in range(int(g.integers(0, 4))):  # moving cars in the lanes
        lane = g.choice([-1, 1]) * g.uniform(1.5, max(1.6, half - 2.8))
        _car(g, bx, lane, g.uniform(-50, 50), 0.0 if lane > 0 else math.pi)
    paint = Material(colour_a=(0.85, 0.85, 0.8))
    period, dash = g.uniform(6.0, 12.0), g.uniform(1.5, 3.0)
    for k in range(int(100 // period)):  # dashed centre line, 12 cm wide, 5 mm proud of the road
        bx.add([0.0, -0.0025, -50.0 + k * period], [0.06, 0.0025, dash / 2], paint)
    return crowns, radii, cmats


def sample_street_scene(rng: Any, textures: Optional[Sequence[str]] = None) -> Scene:
    """A random street of world version 3 (see the module notes).

    Args:
        rng: ``numpy.random.Generator`` or integer seed.
        textures: texture families of the buildings, road and sidewalks (default all of
            :data:`~.world3.TEXTURE_FAMILIES_V3`).

    Returns:
        An outdoor :class:`Scene`: ground (the road) at y = 0, the street along z,
        ``layout`` ``"street"`` or ``"crossing"``; sky pixels are invalid when rendered.
    """
    g = _rng(rng)
    tex = _families(textures, TEXTURE_FAMILIES_V3, "texture")
    half = g.uniform(3.0, 7.0)  # half the road width
    curb, walk = g.uniform(0.12, 0.18), g.uniform(1.5, 4.0)
    bx = _Boxes()
    pave = _material_v3(g, _pool(("tiles", "plain", "checker", "noise", "parquet", "bricks"), tex), light=True)
    for side in (-1, 1):  # boxes 0 and 1: the sidewalks
        bx.add([side * (half + walk / 2), -curb / 2, 0.0], [walk / 2, curb / 2, _HALF_LENGTH], pave)
    cross = None
    if g.uniform() < 0.35:
        z0 = g.uniform(-30.0, 30.0)
        cross = (z0, z0 + 2 * half)
    for side in (-1, 1):
        _buildings(g, bx, half + walk, side, tex, cross)
    crowns, radii, cmats = _street_furniture(g, bx, half, curb, walk, tex)
    road = _material_v3(g, _pool(("noise", "plain", "marble", "grid"), tex))  # its pattern and period
    grey = g.uniform(0.12, 0.4) * (1 + g.uniform(-0.05, 0.05, 3))  # asphalt: dark, nearly grey
    road = Material(colour_a=tuple(float(v) for v in grey),  # type: ignore[arg-type]
                    colour_b=tuple(float(v) for v in grey * g.uniform(0.5, 0.85)),  # type: ignore[arg-type]
                    pattern=road.pattern, scale=road.scale, axis=road.axis)
    sky = Material(colour_a=(0.85, 0.9, 0.97), colour_b=(0.35, 0.55, 0.9), pattern=PATTERNS["waves"], scale=400.0)
    elev, az = g.uniform(math.radians(15), math.radians(75)), g.uniform(-math.pi, math.pi)
    sun = np.array([math.cos(elev) * math.sin(az), math.sin(elev), math.cos(elev) * math.cos(az)])
    exposure = math.exp(g.uniform(math.log(0.6), math.log(1.5)))
    waves = g.normal(size=(3, 3))
    return Scene(
        kind="outdoor", box_centres=np.array(bx.c).reshape(-1, 3), box_half=np.array(bx.h).reshape(-1, 3),
        box_yaw=np.array(bx.yaw), sphere_centres=np.array(crowns).reshape(-1, 3), sphere_radii=np.array(radii),
        ground_y=0.0, sky_radius=1000.0, materials=(*bx.mats, *cmats, road, sky), sun=sun,
        ambient=float(g.uniform(0.25, 0.5)), tint=(exposure, exposure, exposure),
        waves=waves / np.linalg.norm(waves, axis=1, keepdims=True), wave_phase=g.uniform(0, 2 * math.pi, 3),
        depth_cap=STREET_DEPTH_CAP, layout="street" if cross is None else "crossing",
    )


def sample_street_pose(scene: Scene, rng: Any, max_pitch: float = math.radians(10.0),
                       max_roll: float = math.radians(5.0), clearance: float = 0.4,
                       max_tries: int = 1000) -> Pose:
    """A camera on the road (75 %) or a sidewalk of a street scene, looking mostly along the street.

    Heights come from :func:`~.world3.draw_camera_height` (car roof, person, robot); yaw is
    along the street (either way, +-25 degrees) in 80 % of the views, else any direction.

    Raises:
        ValueError: ``scene`` is not a street scene, or no free position was found.
    """
    if scene.kind != "outdoor" or not scene.layout.startswith(("street", "crossing")):
        raise ValueError("sample_street_pose needs a scene from sample_street_scene")
    g = _rng(rng)
    half = float(scene.box_centres[1, 0] - scene.box_half[1, 0])
    walk, curb = 2 * float(scene.box_half[1, 0]), 2 * float(scene.box_half[1, 1])
    for _ in range(max_tries):
        on_road = g.uniform() < 0.75
        if on_road:
            x, base = g.uniform(-half + 1.0, half - 1.0), 0.0
        else:
            x, base = g.choice([-1, 1]) * (half + g.uniform(0.5, max(0.6, walk - 0.5))), curb
        pos = np.array([x, -(base + draw_camera_height(g, "outdoor")), g.uniform(-20.0, 20.0)])
        if scene.signed_distance(pos) < clearance:
            continue
        yaw = (g.choice([0.0, math.pi]) + g.uniform(-1, 1) * math.radians(25)) if g.uniform() < 0.8 \
            else g.uniform(-math.pi, math.pi)
        yaw = (yaw + math.pi) % (2 * math.pi) - math.pi
        return Pose.from_angles(pos, yaw, g.uniform(-max_pitch, max_pitch), g.uniform(-max_roll, max_roll))
    raise ValueError(f"no free street camera position with clearance {clearance} m found in {max_tries} tries")
