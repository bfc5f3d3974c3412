"""A pre-rendered cache of synthetic views, so that training never waits for the renderer.

One command rebuilds it deterministically from its seed (into a folder outside the
repository, by default ``~/.cache/dac_models/views/<name>``)::

    python -m dac_models.data.render.cache --name indoor_v1 --views 12000 --size 240 320 \\
        --vfov 45 95 --exclude-textures bricks --exclude-furniture sofa --workers 2

View ``i`` is exactly what :class:`~dac_models.data.datasets.synthetic.SyntheticDataset`
with the same ``seed`` renders as view ``i`` (same scene seed, pose and world options),
through a pinhole of its own random vertical FoV.  The folder holds memory-mapped arrays:
``image.npy`` ``(N, H, W, 3)`` uint8, ``depth.npy`` ``(N, H, W)`` float32 exact range,
``camera.npy`` ``(N, 13)`` (fx, fy, cx, cy, row-major ``R_gravity_from_cam``),
``scene_seed.npy`` ``(N,)`` and ``done.npy`` ``(N,)``; ``meta.json`` records the recipe.
An interrupted build resumes where it stopped; a different recipe in the same folder is
refused.  :class:`~dac_models.data.datasets.synthetic.SyntheticCacheDataset` reads it.
``--world-version 3`` renders the generalisation world (:mod:`.world3`, :mod:`.street`); the
default, 2, is the world of the shipped model and of every cache built before version 3.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, List, Optional, Sequence, Tuple

import numpy as np

if TYPE_CHECKING:
    from camgeo import Pinhole

__all__ = ["CACHE_VERSION", "default_cache_root", "view_seed", "view_camera", "build_cache", "open_cache", "main"]

CACHE_VERSION = 1
_ARRAYS = ("image", "depth", "camera", "scene_seed", "done")


def default_cache_root() -> Path:
    """``$DAC_MODELS_CACHE`` or ``~/.cache/dac_models``, plus ``views``."""
    base = os.environ.get("DAC_MODELS_CACHE") or os.path.join(os.path.expanduser("~"), ".cache", "dac_models")
    return Path(base) / "views"


def view_seed(seed: int, i: int) -> int:
    """Scene seed of view ``i`` (the derivation :class:`SyntheticDataset` uses)."""
    return int(np.random.SeedSequence([int(seed), int(i)]).generate_state(1)[0])


def view_camera(seed: int, i: int, size: Sequence[int], vfov_deg: Tuple[float, float]) -> Pinhole:
    """The pinhole of view ``i``: vertical FoV uniform in ``vfov_deg``, centred principal point."""
    import camgeo

    g = np.random.default_rng(np.random.SeedSequence([int(seed), int(i), 0xCA3]))
    h, w = (int(v) for v in size)
    fy = (h / 2) / math.tan(math.radians(g.uniform(*vfov_deg)) / 2)
    return camgeo.Pinhole(width=w, height=h, fx=fy, fy=fy, cx=(w - 1) / 2, cy=(h - 1) / 2)


def _recipe(views: int, size: Sequence[int], vfov_deg: Sequence[float], seed: int, kind: str,
            max_pitch_deg: float, max_roll_deg: float, world: Dict[str, Any], world_version: int = 2
            ) -> Dict[str, Any]:
    from .world import WORLD_VERSIONS

    if isinstance(world_version, bool) or world_version not in WORLD_VERSIONS:
        raise ValueError(f"world_version must be one of {list(WORLD_VERSIONS)}, got {world_version!r}")
    vfov = [float(v) for v in vfov_deg]
    if len(vfov) != 2 or not all(0.0 < v < 180.0 for v in vfov):
        raise ValueError(f"vfov_deg must be a range (min, max) of vertical FoVs in (0, 180) degrees, "
                         f"got {vfov_deg!r}")
    return {"version": CACHE_VERSION, "world_version": int(world_version), "views": int(views), "size": [int(v) for v in size],
            "vfov_deg": vfov, "seed": int(seed), "kind": kind,
            "max_pitch_deg": float(max_pitch_deg), "max_roll_deg": float(max_roll_deg),
            "world": {k: (list(v) if isinstance(v, (list, tuple)) else v) for k, v in sorted(world.items())}}


def _open(root: Path, recipe: Dict[str, Any], mode: str) -> Dict[str, np.memmap]:
    n = recipe["views"]
    h, w = recipe["size"]
    shapes = {"image": ((n, h, w, 3), np.uint8), "depth": ((n, h, w), np.float32),
              "camera": ((n, 13), np.float64), "scene_seed": ((n,), np.int64), "done": ((n,), np.bool_)}
    out: Dict[str, np.memmap] = {}
    for name, (shape, dtype) in shapes.items():
        path = root / f"{name}.npy"
        if mode == "w+" and not path.exists():
            out[name] = np.lib.format.open_memmap(path, mode="w+", dtype=dtype, shape=shape)
        else:
            out[name] = np.load(path, mmap_mode="r+" if mode == "w+" else "r")
            if out[name].shape != shape or out[name].dtype != dtype:
                raise ValueError(f"view cache {str(root)!r}: {name}.npy has shape {out[name].shape} "
                                 f"{out[name].dtype}, expected {shape} {np.dtype(dtype)}")
    return out


def _render_range(root: str, recipe: Dict[str, Any], idx: List[int]) -> int:
    from .sampling import render_view

    arrs = _open(Path(root), recipe, "w+")
    world = dict(recipe["world"])
    for i in idx:
        cam = view_camera(recipe["seed"], i, recipe["size"], recipe["vfov_deg"])
        s = view_seed(recipe["seed"], i)
        v = render_view(cam, s, kind=recipe["kind"], max_pitch=math.radians(recipe["max_pitch_deg"]),
                        max_roll=math.radians(recipe["max_roll_deg"]), world_version=recipe["world_version"],
                        **world)
        arrs["image"][i] = v.image
        arrs["depth"][i] = np.where(v.valid, v.depth, 0.0)
        arrs["camera"][i, :4] = (cam.fx, cam.fy, cam.cx, cam.cy)
        arrs["camera"][i, 4:] = np.asarray(v.sample.R_gravity_from_cam).reshape(9)
        arrs["scene_seed"][i] = s
        arrs["done"][i] = True
    for a in arrs.values():
        a.flush()
    return len(idx)


def build_cache(root: Any, views: int, size: Sequence[int] = (240, 320), vfov_deg: Sequence[float] = (45.0, 95.0),
                seed: int = 0, kind: str = "indoor", max_pitch_deg: float = 30.0, max_roll_deg: float = 10.0,
                workers: int = 1, chunk: int = 200, progress: bool = True, world_version: int = 2,
                **world: Any) -> Path:
    """Render (or finish rendering) the cache in ``root``; returns ``root``.

    Args:
        root: cache folder (created).
        views: number of views.
        size: image ``(H, W)``.
        vfov_deg: range of the per-view vertical FoV (degrees).
        seed: base seed (as :class:`SyntheticDataset`'s ``seed``).
        kind: ``"indoor"`` or ``"outdoor"``.
        max_pitch_deg, max_roll_deg: pose ranges.
        workers: rendering processes.
        chunk: views per task.
        progress: print progress to stderr.
        world_version: the world the views come from (2, the default, or 3; recorded in
            ``meta.json``, so a cache is never finished with another world).
        world: indoor world options (``textures=``, ``furniture=``, ...).
    """
    root = Path(root).expanduser()
    recipe = _recipe(views, size, vfov_deg, seed, kind, max_pitch_deg, max_roll_deg, world, world_version)
    root.mkdir(parents=True, exist_ok=True)
    meta = root / "meta.json"
    if meta.exists():
        old = json.loads(meta.read_text(encoding="utf-8"))
        if old != recipe:
            raise ValueError(f"view cache {str(root)!r} was built with another recipe ({old}); "
                             "choose another folder or delete it")
    else:
        meta.write_text(json.dumps(recipe, indent=1) + "\n", encoding="utf-8")
    done = _open(root, recipe, "w+")["done"]
    todo = [int(i) for i in np.flatnonzero(~np.asarray(done))]
    tasks = [todo[k:k + chunk] for k in range(0, len(todo), chunk)]
    t0, n_done = time.perf_counter(), 0
    if workers <= 1:
        results: Any = (_render_range(str(root), recipe, t) for t in tasks)
        for n in results:
            n_done += n
            _progress(progress, n_done, len(todo), t0)
    else:
        import multiprocessing as mp

        with mp.get_context("spawn").Pool(workers) as pool:
            for n in pool.imap_unordered(_star, [(str(root), recipe, t) for t in tasks]):
                n_done += n
                _progress(progress, n_done, len(todo), t0)
    return root


def _star(args: Any) -> int:
    return _render_range(*args)


def _progress(on: bool, n: int, total: int, t0: float) -> None:
    if on:
        dt = time.perf_counter() - t0
        print(f"rendered {n}/{total} views, {n / max(dt, 1e-9):.1f} views/s", file=sys.stderr, flush=True)


def open_cache(root: Any, length: Optional[int] = None) -> Dict[str, Any]:
    """``{"meta": recipe, "image": memmap, ...}`` of a cache (read-only).

    Args:
        root: cache folder.
        length: only the first ``length`` views are needed (they must be rendered; a
            build stopped early is usable this way).  Default: all of them.
    """
    root = Path(root).expanduser()
    meta = root / "meta.json"
    if not meta.is_file():
        raise FileNotFoundError(f"no view cache at {str(root)!r} (missing meta.json); build it with "
                                "python -m dac_models.data.render.cache")
    recipe = json.loads(meta.read_text(encoding="utf-8"))
    arrs: Dict[str, Any] = dict(_open(root, recipe, "r"))
    done = np.asarray(arrs["done"])
    n = len(done) if length is None else int(length)
    if not done[:n].all():
        first = int(np.argmin(done))
        raise ValueError(f"view cache {str(root)!r} is incomplete: views from {first} on are missing (asked for "
                         f"{n}); rerun its build command to finish it, or use at most length={first}")
    arrs["meta"] = recipe
    return arrs


def main(argv: Optional[Sequence[str]] = None) -> int:
    ap = argparse.ArgumentParser(description="Render a cache of synthetic training views.")
    ap.add_argument("--name", default="indoor_v1", help="folder name under the cache root")
    ap.add_argument("--out", default=None, help="cache folder (default: <cache root>/<name>)")
    ap.add_argument("--views", type=int, default=12000)
    ap.add_argument("--size", type=int, nargs=2, default=(240, 320), metavar=("H", "W"))
    ap.add_argument("--vfov", type=float, nargs=2, default=(45.0, 95.0))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--kind", default="indoor", choices=("indoor", "outdoor"))
    ap.add_argument("--max-pitch", type=float, default=30.0)
    ap.add_argument("--max-roll", type=float, default=10.0)
    ap.add_argument("--exclude-textures", nargs="*", default=())
    ap.add_argument("--exclude-furniture", nargs="*", default=())
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--world-version", type=int, default=2, choices=(2, 3),
                    help="2: the world of the shipped model and its test sets; 3: the generalisation world "
                         "(wide texture periods, more families, randomised light, the street world outdoors)")
    args = ap.parse_args(argv)
    from .world import FURNITURE_FAMILIES, TEXTURE_FAMILIES
    from .world3 import FURNITURE_FAMILIES_V3, TEXTURE_FAMILIES_V3

    v3 = args.world_version == 3
    if args.kind == "outdoor" and (args.exclude_furniture or (args.exclude_textures and not v3)):
        print("error: --exclude-furniture applies to indoor views (outdoor views take --exclude-textures "
              "with --world-version 3)", file=sys.stderr)
        return 2
    world: Dict[str, Any] = {}
    for key, known, ex in (("textures", TEXTURE_FAMILIES_V3 if v3 else TEXTURE_FAMILIES, args.exclude_textures),
                           ("furniture", FURNITURE_FAMILIES_V3 if v3 else FURNITURE_FAMILIES,
                            args.exclude_furniture)):
        bad = sorted(set(ex) - set(known))
        if bad:
            print(f"error: --exclude-{key}: unknown families {bad}; known: {list(known)}", file=sys.stderr)
            return 2
        if ex:
            world[key] = [f for f in known if f not in ex]
    out = Path(args.out) if args.out else default_cache_root() / args.name
    try:
        build_cache(out, args.views, args.size, args.vfov, args.seed, args.kind, args.max_pitch, args.max_roll,
                    workers=args.workers, world_version=args.world_version, **world)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
