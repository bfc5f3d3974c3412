"""Scene and pose sampling: outdoor streets, :func:`sample_scene`, :func:`sample_pose`, :func:`render_view`.

Everything is deterministic from a seed or a ``numpy.random.Generator``; indoor scenes come
from :mod:`.world`.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from camgeo.cameras.base import CameraModel

from .raster import Pose, RenderResult, render
from .scene import CHECKER, PLAIN, STRIPES, WAVES, Material, Scene
from .street import sample_street_pose, sample_street_scene
from .world import WORLD_VERSIONS, _rng, sample_indoor_scene
from .world3 import draw_camera_height, sample_indoor_scene_v3, sees_floor_or_ceiling

__all__ = ["sample_outdoor_scene", "sample_scene", "sample_pose", "render_view"]


def _colour(rng: np.random.Generator, lo: float = 0.15, hi: float = 0.95) -> Tuple[float, float, float]:
    c = rng.uniform(lo, hi, size=3)
    return (float(c[0]), float(c[1]), float(c[2]))


def _random_material(rng: np.random.Generator, scale: Tuple[float, float], patterns: Sequence[int]) -> Material:
    a = _colour(rng)
    b = tuple(float(x) for x in np.clip(np.asarray(a) * rng.uniform(0.3, 0.7) + rng.uniform(-0.1, 0.1, 3), 0, 1))
    return Material(
        colour_a=a,
        colour_b=b,  # type: ignore[arg-type]
        pattern=int(rng.choice(patterns)),
        scale=float(rng.uniform(*scale)),
        axis=int(rng.choice([0, 1, 2])),
    )


def _waves(rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
    w = rng.normal(size=(3, 3))
    return w / np.linalg.norm(w, axis=1, keepdims=True), rng.uniform(0, 2 * math.pi, 3)


def sample_outdoor_scene(
    rng: Any,
    n_buildings: Tuple[int, int] = (8, 20),
    n_spheres: Tuple[int, int] = (0, 5),
    sky_radius: float = 1000.0,
) -> Scene:
    """A random street-like scene: ground plane, building boxes, spheres, sky dome.

    Args:
        rng: ``numpy.random.Generator`` or integer seed.
        n_buildings: inclusive range of the number of buildings.
        n_spheres: inclusive range of the number of spheres (trees, domes).
        sky_radius: radius of the sky dome around the origin (metres).

    Returns:
        An outdoor :class:`Scene` (ground at y = 0; free area of radius >= 5 m around the origin).
    """
    g = _rng(rng)
    mats: List[Material] = []
    centres, halves, yaws = [], [], []
    bmats = []
    for _ in range(int(g.integers(n_buildings[0], n_buildings[1] + 1))):
        hx, hz = g.uniform(2.0, 10.0, size=2)
        hy = g.uniform(2.0, 15.0)
        r = math.hypot(hx, hz)
        dist = g.uniform(r + 5.0, r + 80.0)
        ang = g.uniform(-math.pi, math.pi)
        centres.append([dist * math.sin(ang), -hy, dist * math.cos(ang)])
        halves.append([hx, hy, hz])
        yaws.append(g.uniform(-math.pi, math.pi))
        m = _random_material(g, (0.8, 3.0), [STRIPES, CHECKER, WAVES, PLAIN])
        bmats.append(m)
    sc, sr, smats = [], [], []
    for _ in range(int(g.integers(n_spheres[0], n_spheres[1] + 1))):
        r = g.uniform(0.8, 3.0)
        dist = g.uniform(r + 5.0, 60.0)
        ang = g.uniform(-math.pi, math.pi)
        sc.append([dist * math.sin(ang), -r - g.uniform(0, 2.0), dist * math.cos(ang)])
        sr.append(r)
        smats.append(_random_material(g, (0.3, 1.0), [PLAIN, WAVES, CHECKER]))
    ground = _random_material(g, (1.0, 3.0), [CHECKER, WAVES])
    sky = Material(colour_a=(0.85, 0.9, 0.97), colour_b=(0.35, 0.55, 0.9), pattern=WAVES, scale=400.0)
    mats = bmats + smats + [ground, sky]
    waves, phase = _waves(g)
    elev = g.uniform(math.radians(20), math.radians(70))
    az = g.uniform(-math.pi, math.pi)
    sun = np.array([math.cos(elev) * math.sin(az), math.sin(elev), math.cos(elev) * math.cos(az)])
    return Scene(
        kind="outdoor",
        box_centres=np.array(centres).reshape(-1, 3),
        box_half=np.array(halves).reshape(-1, 3),
        box_yaw=np.array(yaws),
        sphere_centres=np.array(sc).reshape(-1, 3),
        sphere_radii=np.array(sr),
        ground_y=0.0,
        sky_radius=float(sky_radius),
        materials=tuple(mats),
        sun=sun,
        ambient=float(g.uniform(0.3, 0.45)),
        waves=waves,
        wave_phase=phase,
        depth_cap=200.0,
    )


def _check_version(world_version: Any) -> int:
    if isinstance(world_version, bool) or world_version not in WORLD_VERSIONS:
        raise ValueError(f"world_version must be one of {list(WORLD_VERSIONS)}, got {world_version!r}")
    return int(world_version)


def sample_scene(rng: Any, kind: str = "indoor", world_version: int = 2, **world: Any) -> Scene:
    """A scene of ``kind`` from world version ``world_version``.

    Version 2 (the default): :func:`~.world.sample_indoor_scene` or :func:`sample_outdoor_scene`;
    version 3: :func:`~.world3.sample_indoor_scene_v3` or :func:`~.street.sample_street_scene`.

    ``world``: keyword arguments of the indoor sampler (``textures=``, ``furniture=``, ...); in
    version 3 the street takes ``textures=`` as well.
    """
    version = _check_version(world_version)
    if kind == "indoor":
        return sample_indoor_scene(rng, **world) if version == 2 else sample_indoor_scene_v3(rng, **world)
    if kind != "outdoor":
        raise ValueError(f"kind must be 'indoor' or 'outdoor', got {kind!r}")
    if version == 3:
        extra = sorted(set(world) - {"textures"})
        if extra:
            raise ValueError(f"scene options {extra} apply to indoor scenes only")
        return sample_street_scene(rng, **world)
    if world:
        raise ValueError(f"scene options {sorted(world)} apply to indoor scenes only")
    return sample_outdoor_scene(rng)


def sample_pose(
    scene: Scene,
    rng: Any,
    max_pitch: float = math.radians(30.0),
    max_roll: float = math.radians(10.0),
    yaw_range: Tuple[float, float] = (-math.pi, math.pi),
    height: Union[None, Tuple[float, float], Callable[[np.random.Generator], float]] = None,
    clearance: Optional[float] = None,
    max_tries: int = 1000,
    min_view_range: Optional[float] = None,
    accept: Optional[Callable[[Scene, Pose], bool]] = None,
) -> Pose:
    """A random camera pose in free space, at least ``clearance`` metres from every surface.

    Args:
        scene: the scene (indoor poses stay inside the room, outdoor ones within
            4 m of the origin).
        rng: ``numpy.random.Generator`` or integer seed.
        max_pitch: pitch drawn uniformly from ``[-max_pitch, max_pitch]`` (radians).
        max_roll: roll drawn uniformly from ``[-max_roll, max_roll]`` (radians).
        yaw_range: yaw interval (radians).
        height: camera height above the floor / ground (metres): a range drawn uniformly
            (default (0.3, 1.8) indoor, robot to person height; (1.2, 2.0) outdoor) or a
            function of the generator that draws one height.
        clearance: smallest distance to any surface (metres); default 0.25 indoor, 0.4 outdoor.
        max_tries: rejection-sampling budget before ``ValueError``.
        min_view_range: the optical axis must travel at least this far (metres) before it
            hits a surface, as a photographer frames a view instead of a wall at arm's
            length; default 1.0 indoor, none outdoor (0 turns it off).
        accept: a further test a pose must pass (``accept(scene, pose)``), e.g.
            :func:`~.world3.sees_floor_or_ceiling`.

    Returns:
        A :class:`Pose`.
    """
    g = _rng(rng)
    if height is None:
        height = (0.3, 1.8) if scene.kind == "indoor" else (1.2, 2.0)
    if clearance is None:
        clearance = 0.25 if scene.kind == "indoor" else 0.4
    if min_view_range is None:
        min_view_range = 1.0 if scene.kind == "indoor" else 0.0
    if scene.room is not None and np.any(scene.room[1][[0, 2]] - scene.room[0][[0, 2]] <= 2 * clearance):
        raise ValueError(f"the room is too small for a camera with clearance {clearance} m from the walls")
    for _ in range(max_tries):
        if scene.room is not None:
            lo, hi = scene.room
            x = g.uniform(lo[0] + clearance, hi[0] - clearance)
            z = g.uniform(lo[2] + clearance, hi[2] - clearance)
            top = hi[1]
        else:
            x, z = g.uniform(-4.0, 4.0, size=2)
            top = scene.ground_y if scene.ground_y is not None else 0.0
        y = top - (height(g) if callable(height) else g.uniform(*height))
        pos = np.array([x, y, z])
        if scene.signed_distance(pos) >= clearance:
            yaw = g.uniform(*yaw_range)
            pitch = g.uniform(-max_pitch, max_pitch)
            roll = g.uniform(-max_roll, max_roll)
            pose = Pose.from_angles(pos, yaw, pitch, roll)
            if min_view_range > 0:
                axis = pose.R_world_from_cam[:, 2]
                if float(scene.intersect(pos, axis[None])[0][0]) < min_view_range:
                    continue
            if accept is not None and not accept(scene, pose):
                continue
            return pose
    raise ValueError(f"no free camera position with clearance {clearance} m found in {max_tries} tries")


def render_view(
    camera: CameraModel,
    seed: int,
    kind: str = "indoor",
    max_pitch: float = math.radians(30.0),
    max_roll: float = math.radians(10.0),
    sky_is_valid: bool = False,
    world_version: int = 2,
    texture_scale: float = 1.0,
    **world: Any,
) -> RenderResult:
    """Scene, pose and render from one integer seed (deterministic).

    Args:
        camera: any ``camgeo`` camera.
        seed: integer seed; the same seed gives identical arrays.
        kind: ``"indoor"`` or ``"outdoor"``.
        max_pitch: pitch range of the random pose (radians).
        max_roll: roll range of the random pose (radians).
        sky_is_valid: see :func:`render`.
        world_version: 2 (default: what test sets, demo scenes and view caches have always
            rendered) or 3 (the generalisation world: :mod:`.world3` indoors, :mod:`.street`
            outdoors, camera heights of people and robots).
        texture_scale: every texture period times this factor (:func:`render`); the scene and
            the pose do not change with it.
        world: indoor scene options (:func:`~.world.sample_indoor_scene`: ``textures``,
            ``furniture``, ...).

    Returns:
        :class:`RenderResult`; ``sample.meta`` records the seed.
    """
    g = np.random.default_rng(np.random.SeedSequence([int(seed), 0xDAC]))
    scene = sample_scene(g, kind, world_version, **world)
    if world_version == 2:
        pose = sample_pose(scene, g, max_pitch=max_pitch, max_roll=max_roll)
    elif kind == "indoor":
        pose = sample_pose(scene, g, max_pitch=max_pitch, max_roll=max_roll, height=draw_camera_height,
                           accept=lambda sc, p: sees_floor_or_ceiling(sc, p.t_world_from_cam, p.R_world_from_cam))
    else:
        pose = sample_street_pose(scene, g, max_pitch=max_pitch, max_roll=max_roll)
    meta: Dict[str, Any] = {"seed": int(seed), "layout": scene.layout}
    if world_version != 2:
        meta["world_version"] = int(world_version)
    if texture_scale != 1.0:
        meta["texture_scale"] = float(texture_scale)
    return render(scene, camera, pose, sky_is_valid=sky_is_valid, meta=meta, texture_scale=texture_scale)
