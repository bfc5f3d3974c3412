"""Video files, frame folders, globs and streams: one camera, one plan, many frames.

:class:`FrameSource` reads frames (RGB uint8) from a video file (``cv2.VideoCapture``), a
folder of images (natural order: ``frame_9`` before ``frame_10``), a glob pattern, or any
iterable of images; :func:`predict_video` runs a :class:`~dac_models.infer.DepthAnyCamera` on
them with the camera's :class:`~dac_models.infer.InferencePlan` built once, decoding the next
frames in a background thread while the network runs.

Sharding: ``shard=(rank, world_size)`` keeps the frames whose index is ``rank`` modulo
``world_size`` (the others of a video are skipped with ``grab()``, never converted), so
``torchrun`` processes split a sequence between them (see :mod:`dac_models.distributed`).
"""

from __future__ import annotations

import dataclasses
import glob
import os
import queue
import re
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any, Dict, Iterable, Iterator, List, Optional, Tuple, Union

import numpy as np

from .gravity import GravityInfo, GravitySmoother, is_auto
from .images import CameraLike
from .temporal import ScaleStabilizer, apply_scale

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel

__all__ = ["Frame", "FrameSource", "predict_video", "write_sequence", "temporal_meta", "prefetch", "VIDEO_EXTENSIONS", "IMAGE_EXTENSIONS"]

VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv", ".webm", ".m4v", ".mpg", ".mpeg", ".wmv", ".mjpeg")
IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp", ".heic", ".heif", ".hif")


@dataclasses.dataclass(frozen=True)
class Frame:
    """One frame of a sequence.

    Attributes:
        index: position in the sequence (0-based, counting every frame of the source).
        name: a file-name stem: the image's stem, or ``<video stem>_<index:06d>``.
        image: the frame (RGB ``(H, W, 3)`` uint8 for files and videos; as given for iterables).
    """

    index: int
    name: str
    image: Any


def _natural_key(p: Path) -> List[Any]:
    return [int(t) if t.isdigit() else t.lower() for t in re.split(r"(\d+)", p.name)]


def is_video_path(path: Union[str, os.PathLike]) -> bool:
    """Whether ``path`` names a file with a video extension."""
    return Path(path).suffix.lower() in VIDEO_EXTENSIONS


class FrameSource:
    """Frames of a video file, a folder of images, a glob pattern or an iterable of images.

    Args:
        source: a video file (any extension in :data:`VIDEO_EXTENSIONS`), a folder, a glob
            pattern (``"frames/*.png"``), one image file, or an iterable of images (NumPy
            RGB arrays, ``(3, H, W)`` tensors or file paths).

    Attributes:
        kind: ``"video"``, ``"images"`` or ``"iterable"``.
        name: a stem for output names (the video's or folder's name, ``"frames"`` otherwise).
        fps: the video's frame rate (``None`` when unknown or not a video).

    Raises:
        ValueError: the path does not exist, the folder or glob holds no image, or the video
            cannot be opened.
    """

    def __init__(self, source: Any) -> None:
        self.fps: Optional[float] = None
        self._paths: Optional[List[Path]] = None
        self._items: Optional[Iterable[Any]] = None
        self._video: Optional[Path] = None
        if isinstance(source, (str, os.PathLike)):
            s = os.fspath(source)
            p = Path(s)
            if p.is_dir():
                self._paths = sorted((q for q in p.iterdir() if q.is_file() and q.suffix.lower() in IMAGE_EXTENSIONS),
                                     key=_natural_key)
                if not self._paths:
                    raise ValueError(f"folder {s!r} holds no images ({', '.join(IMAGE_EXTENSIONS)})")
                self.kind, self.name = "images", p.resolve().name or "frames"
            elif p.is_file() and is_video_path(p):
                self.kind, self.name, self._video = "video", p.stem, p
                cap = self._open()
                fps = float(cap.get(_cv2().CAP_PROP_FPS) or 0.0)
                self.fps = fps if fps > 0 else None
                cap.release()
            elif p.is_file():
                self.kind, self.name, self._paths = "images", p.stem, [p]
            elif any(c in s for c in "*?["):
                self._paths = sorted((Path(q) for q in glob.glob(s) if Path(q).suffix.lower() in IMAGE_EXTENSIONS
                                      and Path(q).is_file()), key=_natural_key)
                if not self._paths:
                    raise ValueError(f"the pattern {s!r} matches no image files")
                self.kind, self.name = "images", self._paths[0].parent.resolve().name or "frames"
            else:
                raise ValueError(f"video, folder or image {s!r} does not exist")
        else:
            try:
                iter(source)
            except TypeError:
                raise TypeError("source must be a video file, a folder, a glob pattern or an iterable of images, "
                                f"got {type(source).__name__}") from None
            self.kind, self.name, self._items = "iterable", "frames", source

    def _open(self) -> Any:
        cap = _cv2().VideoCapture(str(self._video))
        if not cap.isOpened():
            raise ValueError(f"video {str(self._video)!r} cannot be opened (not a video, or a codec this OpenCV "
                             "build cannot decode)")
        return cap

    def __len__(self) -> int:
        """Number of frames (a video's container count, which some formats only estimate)."""
        if self._paths is not None:
            return len(self._paths)
        if self._video is not None:
            cap = self._open()
            n = int(cap.get(_cv2().CAP_PROP_FRAME_COUNT) or 0)
            cap.release()
            return max(n, 0)
        if hasattr(self._items, "__len__"):
            return len(self._items)  # type: ignore[arg-type]
        raise TypeError("the length of an iterator of frames is unknown")

    def count(self) -> Optional[int]:
        """``len(self)``, or ``None`` when unknown (a generator, a video without a frame count)."""
        try:
            n = len(self)
        except TypeError:
            return None
        return n if n > 0 or self.kind != "video" else None

    def frame_size(self) -> Optional[Tuple[int, int]]:
        """``(width, height)`` of the first frame, read without decoding the sequence (``None`` for an iterable).

        Raises:
            ValueError: the first image is unreadable, or the video cannot be opened or has no frame.
        """
        if self._paths is not None:
            from .images import image_size

            return image_size(self._paths[0])
        if self._video is None:
            return None
        cv2 = _cv2()
        cap = self._open()
        try:
            w, h = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH) or 0), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT) or 0)
            if w <= 0 or h <= 0:
                ok, bgr = cap.read()
                if not ok:
                    raise ValueError(f"video {str(self._video)!r} has no frame")
                h, w = bgr.shape[:2]
        finally:
            cap.release()
        return w, h

    def frames(self, shard: Optional[Tuple[int, int]] = None) -> Iterator[Frame]:
        """The frames in order; with ``shard=(rank, world)`` only those with ``index % world == rank``."""
        rank, world = _check_shard(shard)
        if self._paths is not None:
            from .images import load_image

            for i, p in enumerate(self._paths):
                if i % world == rank:
                    yield Frame(i, p.stem, load_image(p))
        elif self._video is not None:
            cap = self._open()
            try:
                i = 0
                while True:
                    if i % world != rank:
                        if not cap.grab():
                            return
                    else:
                        ok, bgr = cap.read()
                        if not ok:
                            return
                        yield Frame(i, f"{self.name}_{i:06d}", np.ascontiguousarray(bgr[..., ::-1]))
                    i += 1
            finally:
                cap.release()
        else:
            assert self._items is not None
            for i, item in enumerate(self._items):
                if i % world == rank:
                    name = Path(item).stem if isinstance(item, (str, os.PathLike)) else f"frame_{i:06d}"
                    yield Frame(i, name, item)

    def __iter__(self) -> Iterator[Frame]:
        return self.frames()

    def __repr__(self) -> str:
        return f"FrameSource(kind={self.kind!r}, name={self.name!r}, frames={self.count()})"


def _cv2() -> Any:
    import cv2

    return cv2


def _check_shard(shard: Optional[Tuple[int, int]]) -> Tuple[int, int]:
    if shard is None:
        return 0, 1
    try:
        rank, world = (int(v) for v in shard)
    except (TypeError, ValueError):
        raise ValueError(f"shard must be (rank, world_size), got {shard!r}") from None
    if world < 1 or not 0 <= rank < world:
        raise ValueError(f"shard must be (rank, world_size) with 0 <= rank < world_size, got {shard!r}")
    return rank, world


def prefetch(it: Iterable[Any], depth: int = 2) -> Iterator[Any]:
    """Iterate ``it`` in a background thread, up to ``depth`` items ahead (0: in this thread).

    Errors raised by ``it`` are re-raised here; closing the generator stops the thread.
    """
    if depth <= 0:
        yield from it
        return
    q: queue.Queue = queue.Queue(maxsize=depth)
    stop = threading.Event()

    def put(item: Any) -> bool:
        while not stop.is_set():
            try:
                q.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def work() -> None:
        try:
            for x in it:
                if not put(("item", x)):
                    return
            put(("end", None))
        except BaseException as exc:  # noqa: BLE001 - handed to the consumer
            put(("error", exc))

    t = threading.Thread(target=work, name="dac-frame-reader", daemon=True)
    t.start()
    try:
        while True:
            kind, x = q.get()
            if kind == "end":
                return
            if kind == "error":
                raise x
            yield x
    finally:
        stop.set()


def predict_video(
    predictor: Any,
    source: Any,
    camera: CameraLike,
    pitch: float = 0.0,
    roll: float = 0.0,
    mask: Any = None,
    *,
    view: Optional[Any] = None,
    batch_size: int = 1,
    shard: Optional[Tuple[int, int]] = None,
    progress: Union[bool, str] = False,
    prefetch_frames: int = 2,
    gravity_every: int = 1,
    temporal: bool = True,
) -> Iterator[Any]:
    """Predict every frame of ``source`` with one camera, reusing its plan.

    Args:
        predictor: a :class:`~dac_models.infer.DepthAnyCamera`.
        source: a :class:`FrameSource` or what it accepts (video file, folder, glob, iterable).
        camera: the camera of every frame (a camgeo camera, dict or file).
        pitch: camera pitch up (radians), the same for every frame; ``"auto"``: estimated from
            the frames' straight lines and smoothed over the sequence
            (:class:`~dac_models.infer.gravity.GravitySmoother`: confidence-weighted, the previous
            direction as the prior, rounded to 0.25 degrees so a steady camera keeps one plan).
        roll: camera roll (radians), or ``"auto"``.
        mask: optional boolean ``(H, W)`` mask of usable pixels.
        view: the camera's pose as a :class:`camgeo.ErpView` instead of ``pitch`` / ``roll``.
        batch_size: frames per network call.
        shard: ``(rank, world_size)``: predict only this process's frames.
        progress: show a tqdm bar in frames/s (a string is its label).
        prefetch_frames: frames decoded ahead in a background thread (0: none).
        gravity_every: with ``"auto"``, estimate on every n-th frame (the others keep the running value).
        temporal: keep the metric scale stable along the sequence
            (:class:`~dac_models.infer.temporal.ScaleStabilizer`: each frame's depth is multiplied
            by a factor measured against the previous output; sharded, each process stabilises its
            own frames).  ``False``: every frame's scale on its own, bit-identical to
            :meth:`~dac_models.infer.DepthAnyCamera.predict` per frame.

    Yields:
        :class:`~dac_models.infer.DepthPrediction` per frame in order, ``.frame`` set; with
        ``temporal``, ``.temporal`` is the frame's :class:`~dac_models.infer.temporal.ScaleInfo`
        (``range``, ``z`` and ``erp_range`` already scaled by ``.temporal.scale``).

    Raises:
        ValueError: the camera cannot be planned (before any frame is read), a frame's size
            is not the camera's (naming the frame), or the source cannot be read.
    """
    from .images import as_camera

    if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size <= 0:
        raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
    if not isinstance(temporal, (bool, np.bool_)):
        raise TypeError(f"temporal must be True or False, got {temporal!r}")
    src = source if isinstance(source, FrameSource) else FrameSource(source)
    cam = as_camera(camera)
    smoother = GravitySmoother(pitch, roll, every=gravity_every)
    if smoother.active and view is not None:
        raise ValueError("pitch/roll 'auto' estimates the view: pass view=None")
    # FoV / pitch / mask errors before any frame is read; the camera and the view are checked once
    # (with "auto", a level camera stands in for the angles to estimate)
    plan = predictor._plan(cam, predictor._view(0.0 if is_auto(pitch) else pitch, 0.0 if is_auto(roll) else roll,
                                                view), mask)
    rank, world = _check_shard(shard)
    run = _Run(predictor, cam, plan, mask, smoother if smoother.active else None,
               ScaleStabilizer() if temporal else None)
    return _predict_frames(run, src, rank, world, batch_size, progress, prefetch_frames)


def _predict_frames(run: _Run, src: FrameSource, rank: int, world: int, batch_size: int,
                    progress: Union[bool, str], prefetch_frames: int) -> Iterator[Any]:
    bar = None
    if progress:
        from tqdm import tqdm

        n = src.count()
        total = None if n is None else len(range(rank, n, world))
        bar = tqdm(total=total, desc=progress if isinstance(progress, str) else "dac predict", unit="frame")
    try:
        chunk: List[Frame] = []
        for frame in prefetch(src.frames((rank, world)), prefetch_frames):
            chunk.append(frame)
            if len(chunk) == batch_size:
                yield from run(chunk, bar)
                chunk = []
        if chunk:
            yield from run(chunk, bar)
    finally:
        if bar is not None:
            bar.close()


@dataclasses.dataclass
class _Run:
    """What every chunk of a sequence is predicted with: one camera, its plan (or, with gravity
    ``"auto"``, a smoother that picks each frame's view and so its plan from the predictor's cache)."""

    predictor: Any
    camera: CameraModel
    plan: Any
    mask: Any
    smoother: Optional[GravitySmoother]
    stabilizer: Optional[ScaleStabilizer] = None

    def __call__(self, frames: List[Frame], bar: Any) -> Iterator[Any]:
        n = len(frames)
        names = [f"frame {f.name}" for f in frames]
        images: List[Any] = [f.image for f in frames]
        infos: List[Optional[GravityInfo]] = [None] * n
        plans = [self.plan] * n
        if self.smoother is not None or self.stabilizer is not None:
            from .images import image_array

            images = [image_array(im, self.camera, nm) for im, nm in zip(images, names)]
        if self.smoother is not None:
            infos = [self.smoother.update(im, self.camera, mask=self.mask, where=f" of {nm}")
                     for im, nm in zip(images, names)]
            plans = [self.predictor._plan(self.camera, self.predictor._view(g.pitch, g.roll), self.mask)
                     for g in infos if g is not None]
        preds = self.predictor.predict_planned(images, [self.camera] * n, plans, names=names)
        for f, p, g, im in zip(frames, preds, infos, images):
            p.frame = f
            p.gravity = GravityInfo(p.pitch, p.roll) if g is None else dataclasses.replace(g, pitch=p.pitch, roll=p.roll)
            if self.stabilizer is not None:
                p.temporal = self.stabilizer.update(p.range, p.valid, im, p.rays, self.camera)
                apply_scale(p, p.temporal.scale)
            if bar is not None:
                bar.update(1)
            yield p


def write_sequence(predictor: Any, source: Any, camera: CameraLike, writer: Any, *, pitch: Any = 0.0, roll: Any = 0.0,
                   mask: Any = None, batch_size: int = 1, progress: Union[bool, str] = False,
                   dist: Any = None, gravity_every: int = 1, temporal: bool = True) -> Dict[str, Any]:
    """Predict a sequence into a :class:`~dac_models.infer.writers.SequenceWriter`, sharded when a process group runs.

    Every process predicts and writes the PNG / PLY files of its own frames
    (``index % world_size == rank``); rank 0 collects each round's depth maps and writes the
    preview in frame order and ``meta.json``.  The files are those one process writes.  Every
    process passes a writer with the same settings (only rank 0's ever opens the preview).

    Args:
        predictor: a :class:`~dac_models.infer.DepthAnyCamera`.
        source: what :class:`FrameSource` accepts.
        camera: the camera of every frame.
        writer: the :class:`~dac_models.infer.writers.SequenceWriter` (one per process).
        pitch: camera pitch up (radians), or ``"auto"`` (see :func:`predict_video`; sharded, each
            process smooths over its own frames).
        roll: camera roll (radians), or ``"auto"``.
        mask: optional boolean ``(H, W)`` mask.
        batch_size: frames per network call.
        progress: tqdm bar on rank 0 (a string is its label).
        dist: a :class:`~dac_models.distributed.DistInfo` (default: the running process group).
        gravity_every: with ``"auto"``, estimate on every n-th frame.
        temporal: keep the metric scale stable along the sequence (see :func:`predict_video`).

    Returns:
        The ``meta.json`` content on rank 0 (with ``"temporal"``: :func:`temporal_meta`), ``{}`` on the others.
    """
    from ..distributed import all_ranks, current, gather_to_main, merge_shards

    info = current() if dist is None else dist
    # sharded, every process predicts raw frames and rank 0 runs the one stabiliser over each round in frame
    # order (_ShardedScale): the factors are those one process finds
    preds = predict_video(predictor, source, camera, pitch, roll, mask, batch_size=batch_size,
                          shard=(info.rank, info.world_size), progress=progress if info.is_main else False,
                          gravity_every=gravity_every, temporal=temporal and not info.distributed)
    sharded = _ShardedScale(camera, info) if temporal and info.distributed else None
    scales: List[Tuple[int, Dict[str, Any]]] = []  # (frame index, ScaleInfo.to_dict())
    if not info.distributed:
        for p in preds:
            writer.write(p)
            _record_scale(scales, p)
        writer.meta["temporal"] = temporal_meta(scales, temporal)
        return writer.close()
    names: List[Tuple[int, str]] = []
    while True:
        p = next(preds, None)
        if sharded is not None:
            sharded.round(p)
        if p is not None:
            writer.write_files(p)
            names.append((p.frame.index, p.frame.name))
            _record_scale(scales, p)
        if writer.preview:
            got = gather_to_main(None if p is None else (p.frame.index, p.range, p.valid), info)
            for _, rng, ok in sorted((g for g in got or () if g is not None), key=lambda g: g[0]):
                writer.write_preview(rng, ok)
        if all_ranks(p is None, info):
            break
    parts = gather_to_main((names, writer.saturated, writer.gravity, scales), info)
    if parts is None:
        return {}
    writer.meta["temporal"] = temporal_meta([s for part in parts for s in part[3]], temporal)
    return writer.close(frames=merge_shards([part[0] for part in parts]), saturated=sum(part[1] for part in parts),
                        gravity=[g for part in parts for g in part[2]])


class _ShardedScale:
    """One :class:`ScaleStabilizer` for a sharded sequence: each round, every process sends its raw frame
    (index, range, valid, image; its rays once) to rank 0, which updates the stabiliser in frame order and
    sends every process its frame's :class:`~dac_models.infer.temporal.ScaleInfo` back."""

    def __init__(self, camera: CameraLike, info: Any) -> None:
        from .images import as_camera

        self.camera, self.info = as_camera(camera), info
        self.stabilizer = ScaleStabilizer() if info.is_main else None
        self.rays: Any = None
        self.sent_rays = False

    def round(self, p: Any) -> None:
        from ..distributed import gather_all, gather_to_main
        from .images import image_array

        item = None
        if p is not None:
            item = (p.frame.index, p.range, p.valid, p.frame.image, None if self.sent_rays else p.rays)
            self.sent_rays = True
        got = gather_to_main(item, self.info)
        table: Optional[Dict[int, Any]] = None
        if got is not None and self.stabilizer is not None:
            table = {}
            for idx, rng, ok, im, rays in sorted((g for g in got if g is not None), key=lambda g: g[0]):
                self.rays = rays if self.rays is None else self.rays
                table[idx] = self.stabilizer.update(rng, ok, image_array(im, self.camera, f"frame {idx}"), self.rays,
                                                    self.camera)
        table = gather_all(table, self.info)[0]
        if p is not None and table is not None:
            p.temporal = table[p.frame.index]
            apply_scale(p, p.temporal.scale)


def _record_scale(scales: List[Tuple[int, Dict[str, Any]]], p: Any) -> None:
    t = getattr(p, "temporal", None)
    if t is not None:
        scales.append((p.frame.index, {"name": p.frame.name, **t.to_dict()}))


def temporal_meta(scales: List[Tuple[int, Dict[str, Any]]], temporal: bool = True) -> Dict[str, Any]:
    """The ``"temporal"`` entry of a sequence's ``meta.json``.

    Args:
        scales: ``(frame index, entry)`` per frame, an entry being ``{"name": ..., **ScaleInfo.to_dict()}``
            (any order; sharded runs: every process's).
        temporal: whether the scale was stabilised.

    Returns:
        ``{"mode": "per-frame"}``, or ``{"mode": "stabilized", "method": ..., "cuts": [names], "frames":
        [entries in frame order]}`` (each entry: the factor applied to that frame's depth and how it was found).
    """
    if not temporal:
        return {"mode": "per-frame"}
    frames = [e for _, e in sorted(scales, key=lambda s: s[0])]
    return {"mode": "stabilized", "method": "ScaleStabilizer (tracked points, dense check; see docs/dac/video.md)",
            "cuts": [e["name"] for e in frames if e["source"] == "cut"], "frames": frames}
