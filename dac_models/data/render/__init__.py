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
  is the exact dome distance, but the pixels are marked invalid, like a lidar's).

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
from .scene import BRICKS, CHECKER, PATTERNS, PLAIN, PLANKS, STRIPES, TILES, WAVES, Material, Scene
from .world import FURNITURE_FAMILIES, TEXTURE_FAMILIES, sample_indoor_scene

__all__ = [
    "Material", "Scene", "Pose", "RenderResult",
    "sample_indoor_scene", "sample_outdoor_scene", "sample_scene", "sample_pose",
    "render", "render_view",
    "PLAIN", "CHECKER", "STRIPES", "WAVES", "BRICKS", "TILES", "PLANKS", "PATTERNS",
    "TEXTURE_FAMILIES", "FURNITURE_FAMILIES",
]
