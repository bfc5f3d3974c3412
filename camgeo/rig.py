"""Camera rigs: named cameras plus rigid transforms between named frames.

A :class:`Rig` holds cameras by name (``"cam0"``, ``"cam1"``, ...) and the rigid
transforms between frames (camera frames and others such as ``"imu"``).  Every
transform is named ``T_dst_src`` and maps points in frame ``src`` to frame
``dst``: ``p_dst = R p_src + t``.  ``rig.transform(dst, src)`` composes the
stored transforms along any path (inverting where needed), so a Kalibr rig that
stores ``T_cam1_cam0`` and ``T_cam0_imu`` answers ``rig.transform("imu", "cam1")``.

Files: :func:`load_rig` reads the extrinsics of Kalibr (``T_cn_cnm1``,
``T_cam_imu``, OpenVINS' ``T_imu_cam``), Basalt (``T_imu_cam``), ORB-SLAM3
(``Stereo.T_c1_c2``, ``IMU.T_b_c1``, old ``Tlr``/``Tbc``) and VINS-Fusion
(``body_T_camN``) files; :func:`save_rig` writes Kalibr, Basalt and ORB-SLAM3.
See ``docs/io.md``.

Example:
    >>> import numpy as np, camgeo
    >>> cam = camgeo.Pinhole(width=64, height=48, fx=40, fy=40, cx=31.5, cy=23.5)
    >>> T = np.eye(4); T[0, 3] = -0.1           # T_cam1_cam0: cam1 sits 0.1 m to the right
    >>> rig = camgeo.Rig({"cam0": cam, "cam1": cam}, {("cam1", "cam0"): T})
    >>> rig.transform_points([[0.0, 0.0, 1.0]], "cam0", "cam1").tolist()
    [[0.1, 0.0, 1.0]]
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

import numpy as np

from .cameras import CameraModel

__all__ = ["Rig", "load_rig", "save_rig"]

_TOL = 1e-5


def _check_rigid(T: Any, name: str) -> np.ndarray:
    M = np.array(T, dtype=np.float64)
    if M.shape == (3, 4):
        M = np.vstack([M, [0.0, 0.0, 0.0, 1.0]])
    if M.shape != (4, 4):
        raise ValueError(f"{name} must be a 4x4 (or 3x4) rigid transform, got shape {M.shape}")
    if not np.isfinite(M).all():
        raise ValueError(f"{name} has non-finite entries")
    R = M[:3, :3]
    if (np.abs(M[3] - [0, 0, 0, 1]).max() > 0 or np.abs(R).max() > 1 + _TOL  # entries of a rotation lie in [-1, 1]
            or np.abs(R.T @ R - np.eye(3)).max() > _TOL or np.linalg.det(R) <= 0):
        raise ValueError(f"{name} is not rigid (rotation orthonormal with det +1, last row [0, 0, 0, 1])")
    M.setflags(write=False)
    return M


def invert(T: Any) -> np.ndarray:
    """The inverse of a rigid 4x4 transform: ``[R^T, -R^T t]``."""
    M = np.asarray(T, dtype=np.float64)
    out = np.eye(4)
    out[:3, :3] = M[:3, :3].T
    out[:3, 3] = -M[:3, :3].T @ M[:3, 3]
    return out


class Rig:
    """Named cameras and rigid transforms between named frames (immutable).

    Args:
        cameras: ``{name: camera}``; each name is also a frame.
        transforms: ``{(dst, src): T_dst_src}`` with 4x4 (or 3x4) rigid matrices.
            Frames that appear only here (``"imu"``, ``"body"``) are frames too.

    Raises:
        ValueError: a transform that is not rigid, or one from a frame to itself.
        TypeError: cameras or keys of the wrong type.

    When several chains of transforms link two frames, :meth:`transform` uses the
    shortest (their consistency is not checked).
    """

    def __init__(self, cameras: Mapping[str, CameraModel],
                 transforms: Optional[Mapping[Tuple[str, str], Any]] = None) -> None:
        if not isinstance(cameras, Mapping) or not cameras:
            raise TypeError(f"cameras must be a non-empty mapping name -> camera, got {cameras!r:.80}")
        for k, c in cameras.items():
            if not isinstance(k, str) or not k:
                raise TypeError(f"camera names must be non-empty strings, got {k!r}")
            if not isinstance(c, CameraModel):
                raise TypeError(f"cameras[{k!r}] is not a camgeo camera: {c!r:.80}")
        self._cameras: Dict[str, CameraModel] = dict(cameras)
        self._tf: Dict[Tuple[str, str], np.ndarray] = {}
        for key, T in (transforms or {}).items():
            if not (isinstance(key, tuple) and len(key) == 2 and all(isinstance(f, str) and f for f in key)):
                raise TypeError(f"transform keys are (dst, src) frame-name pairs, got {key!r}")
            if key[0] == key[1]:
                raise ValueError(f"transform from a frame to itself: {key!r}")
            self._tf[key] = _check_rigid(T, f"T_{key[0]}_{key[1]}")

    # ---------------------------------------------------------------- access
    @property
    def cameras(self) -> Dict[str, CameraModel]:
        """``{name: camera}`` (a copy)."""
        return dict(self._cameras)

    @property
    def names(self) -> List[str]:
        """Camera names, in order."""
        return list(self._cameras)

    @property
    def frames(self) -> List[str]:
        """Every frame: the cameras, then other frames named by transforms."""
        out = list(self._cameras)
        for d, s in self._tf:
            for f in (d, s):
                if f not in out:
                    out.append(f)
        return out

    @property
    def transforms(self) -> Dict[Tuple[str, str], np.ndarray]:
        """The stored transforms ``{(dst, src): T_dst_src}`` (read-only arrays)."""
        return dict(self._tf)

    def __getitem__(self, name: str) -> CameraModel:
        if name not in self._cameras:
            raise KeyError(f"no camera {name!r}; the rig has {self.names}")
        return self._cameras[name]

    def __len__(self) -> int:
        return len(self._cameras)

    def __repr__(self) -> str:
        tf = ", ".join(f"T_{d}_{s}" for d, s in self._tf)
        return f"Rig(cameras={self.names}, transforms=[{tf}])"

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, Rig) and self._cameras == other._cameras and self._tf.keys() == other._tf.keys()
                and all(np.array_equal(v, other._tf[k]) for k, v in self._tf.items()))

    # ------------------------------------------------------------ geometry
    def transform(self, dst: str, src: str) -> np.ndarray:
        """``T_dst_src`` (4x4): maps points in ``src`` to ``dst``, composed along the
        stored transforms (inverted where needed).

        Raises:
            KeyError: an unknown frame, or no chain of transforms links the two.
        """
        frames = self.frames
        for f in (dst, src):
            if f not in frames:
                raise KeyError(f"no frame {f!r}; the rig has {frames}")
        if dst == src:
            return np.eye(4)
        edges: Dict[str, List[Tuple[str, np.ndarray]]] = {}
        for (d, s), T in self._tf.items():
            edges.setdefault(s, []).append((d, T))  # s -> d
            edges.setdefault(d, []).append((s, invert(T)))
        best: Dict[str, np.ndarray] = {src: np.eye(4)}  # T_f_src
        queue = deque([src])
        while queue:
            f = queue.popleft()
            for g, T_gf in edges.get(f, []):
                if g not in best:
                    best[g] = T_gf @ best[f]
                    if g == dst:
                        return best[g]
                    queue.append(g)
        raise KeyError(f"no transforms connect frame {src!r} to {dst!r} (stored: {list(self._tf)})")

    def rotation(self, dst: str, src: str) -> np.ndarray:
        """``R_dst_src`` (3x3), the rotation part of :meth:`transform`."""
        return self.transform(dst, src)[:3, :3].copy()

    def transform_points(self, points: Any, dst: str, src: str) -> np.ndarray:
        """Points ``(..., 3)`` given in frame ``src``, expressed in frame ``dst``."""
        p = np.asarray(points, dtype=np.float64)
        if p.shape[-1:] != (3,):
            raise ValueError(f"points must have shape (..., 3), got {p.shape}")
        T = self.transform(dst, src)
        return p @ T[:3, :3].T + T[:3, 3]

    def transform_rays(self, rays: Any, dst: str, src: str) -> np.ndarray:
        """Directions ``(..., 3)`` in ``src`` rotated into ``dst`` (no translation)."""
        r = np.asarray(rays, dtype=np.float64)
        if r.shape[-1:] != (3,):
            raise ValueError(f"rays must have shape (..., 3), got {r.shape}")
        return r @ self.rotation(dst, src).T

    def with_transform(self, dst: str, src: str, T: Any) -> Rig:
        """A new rig with ``T_dst_src`` added (or replaced)."""
        tf = dict(self._tf)
        tf[(dst, src)] = T
        return Rig(self._cameras, tf)


PathLike = Union[str, Path]


def _from_data(data: Any) -> Rig:
    return Rig(data.cameras, {(d, s): T for d, s, T in data.transforms})


def load_rig(path: PathLike, format: Optional[str] = None, **options: Any) -> Rig:
    """A rig (cameras and extrinsics) from a calibration file.

    Args:
        path: a Kalibr camchain, Basalt calibration.json, ORB-SLAM3 settings or
            VINS-Fusion config file.
        format: a format name (see :func:`camgeo.io.list_formats`); detected from the
            content if omitted.
        **options: as for :func:`camgeo.load_cameras` (``image_size=`` ...).

    Raises:
        camgeo.io.CameraFileError: the file cannot be read or its format holds no extrinsics.
    """
    from .io import CameraFileError, detect_format
    from .io._base import formats

    p = Path(path)
    if not p.exists():
        raise CameraFileError(p, "no such file")
    name = format if format is not None else detect_format(p)
    fm = formats()
    if name not in fm:
        raise ValueError(f"unknown camera file format {name!r} for {p}; known formats: {', '.join(sorted(fm))}")
    fmt = fm[name]
    if fmt.read_rig is None:
        rigs = sorted(n for n, f in fm.items() if f.read_rig is not None)
        raise CameraFileError(p, f"format {name!r} holds no extrinsics (rig formats: {', '.join(rigs)}); "
                                 "use camgeo.load_cameras()")
    return _from_data(fmt.read_rig(p, dict(options)))


def save_rig(rig: Rig, path: PathLike, format: str, **options: Any) -> None:
    """Write a rig's cameras and extrinsics (``format`` = ``"kalibr"``, ``"basalt"`` or
    ``"orbslam3"``); ``imu="imu"`` names the frame written as the IMU/body."""
    from .io import CameraFileError
    from .io._base import formats

    if not isinstance(rig, Rig):
        raise TypeError(f"rig must be a camgeo.Rig, got {rig!r:.80}")
    fm = formats()
    if format not in fm or fm[format].write_rig is None:
        rigs = sorted(n for n, f in fm.items() if f.write_rig is not None)
        raise ValueError(f"cannot write a rig as {format!r}; rig writers: {', '.join(rigs)}")
    p = Path(path)
    writer = fm[format].write_rig
    assert writer is not None
    try:
        writer(rig, p, dict(options))
    except KeyError as exc:
        raise CameraFileError(p, f"the rig lacks a transform the format needs: {exc.args[0]}") from None


