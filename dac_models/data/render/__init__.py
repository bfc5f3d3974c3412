"""Synthetic RGB-D views for any camera: procedural scenes, ray-cast analytically.

The renderer needs nothing but NumPy.  A :class:`Scene` is a set of analytic primitives in
a gravity-aligned **world frame with +y pointing down** (so a camera pose
``R_world_from_cam`` is directly the :class:`~dac_models.data.Sample`'s
``R_gravity_from_cam``):

* indoor (:mod:`.world`): rooms of realistic metric size (3-8 m, 2.4-3.2 m ceilings), box,
  L-shaped or split in two by a wall with a door opening; doors and windows on the walls;
  furniture of real sizes (tables, chairs, shelves, beds, sofas, cabinets, stairs); 1-3
  lights of varied colour and power; cameras from robot to person height (0.3-1.8 m);
* outdoor: a ground plane, building-like boxes, a few spheres and a sky dome (depth there
  is the exact dome distance, but the pixels are marked invalid, like a lidar's);
* world version 3 (``render_view(..., world_version=3)``; the default stays 2, so every test
  set, demo scene and view cache renders what it always rendered): :mod:`.world3` indoors
  (texture periods log-uniform over 2 cm - 2 m per surface, twelve texture families, light and
  exposure randomised, ceilings 2.3-3.5 m, wardrobes, desks and counters, camera heights of
  people and robots, floor or ceiling always in view) and :mod:`.street` outdoors (roads,
  sidewalks, buildings, cars, poles, trees; sky invalid).

``render(..., texture_scale=k)`` / ``render_view(..., texture_scale=k)`` multiplies every
texture period by ``k`` without touching the scene or the pose: the texture-scale diagnostic
(``benchmarks/bench_texture_scale.py``).

For each pixel the camera's own unit ray (any ``camgeo`` model, cached per camera) is
rotated into the world and intersected with every primitive in closed form, so the depth
is the exact **range** (Euclidean distance along the ray) up to float32 rounding.
Surfaces carry procedural textures from named families (:data:`PATTERNS`: plain,
checker, stripes, waves, bricks, tiles, planks) anchored in world or object coordinates
with a metric scale drawn over a wide range; a family of textures or of furniture can be
held out of training (``render_view(cam, seed, textures=[...], furniture=[...])``).

Everything is deterministic from a seed.  Modules: :mod:`.scene` (scene, intersection),
:mod:`.raster` (shading, :func:`render`), :mod:`.world` (indoor world), :mod:`.sampling`
(outdoor scenes, poses, :func:`render_view`), :mod:`.cache` (pre-rendered view caches).

Example:
    >>> import camgeo
    >>> cam = camgeo.Pinhole(width=64, height=48, fx=40, fy=40, cx=31.5, cy=23.5)
    >>> view = render_view(cam, seed=3)
    >>> view.image.shape, view.depth.dtype, view.sample.depth_kind
    ((48, 64, 3), dtype('float32'), 'range')
"""

from __future__ import annotations

from .raster import Pose, RenderResult, render
from .sampling import render_view, sample_outdoor_scene, sample_pose, sample_scene
from .scene import (
    BRICKS,
    CHECKER,
    DOTS,
    GRID,
    MARBLE,
    NOISE,
    PARQUET,
    PATTERNS,
    PLAIN,
    PLANKS,
    STRIPES,
    TILES,
    WAVES,
    Material,
    Scene,
)
from .street import sample_street_pose, sample_street_scene
from .world import FURNITURE_FAMILIES, TEXTURE_FAMILIES, WORLD_VERSION, WORLD_VERSIONS, sample_indoor_scene
from .world3 import (
    FURNITURE_FAMILIES_V3,
    TEXTURE_FAMILIES_V3,
    draw_camera_height,
    sample_indoor_scene_v3,
    sees_floor_or_ceiling,
)

__all__ = [
    "Material", "Scene", "Pose", "RenderResult",
    "sample_indoor_scene", "sample_outdoor_scene", "sample_scene", "sample_pose",
    "sample_indoor_scene_v3", "sample_street_scene", "sample_street_pose", "draw_camera_height",
    "sees_floor_or_ceiling", "render", "render_view",
    "PLAIN", "CHECKER", "STRIPES", "WAVES", "BRICKS", "TILES", "PLANKS", "NOISE", "DOTS", "GRID", "MARBLE",
    "PARQUET", "PATTERNS", "TEXTURE_FAMILIES", "FURNITURE_FAMILIES", "TEXTURE_FAMILIES_V3",
    "FURNITURE_FAMILIES_V3", "WORLD_VERSION", "WORLD_VERSIONS",
]
