"""Basalt ``calibration.json`` (cereal JSON: ``{"value0": {...}}``).

``intrinsics`` is a list of ``{"camera_type": ..., "intrinsics": {...}}`` and
``resolution`` a list of ``[width, height]``, one per camera.  Camera types
(basalt-headers ``serialization/headers_serialization.h``): ``pinhole``
(fx, fy, cx, cy), ``kb4`` (+ k1..k4), ``ds`` (+ xi, alpha), ``eucm`` (+ alpha,
beta), ``ucm`` (+ alpha), ``fov`` (+ w) and, in later forks,
``pinhole-radtan8`` (+ k1, k2, p1, p2, k3..k6, rpmax).  ``bal`` (no principal
point) is not a camera of an image and is refused.  OpenCV pixel centres: no
shift.  ``rpmax`` (radtan8's validity radius) is read but not kept: camgeo's
OpenCV model derives its own valid region from the coefficients.

``T_imu_cam[i]`` (camera i -> IMU) is ``{px, py, pz, qx, qy, qz, qw}``: translation
and a unit quaternion in that order (cereal's serialisation of Sophus SE3, Hamilton
convention, ``qw`` last); :func:`camgeo.load_rig` names the cameras ``cam0``,
``cam1``, ... and the IMU frame ``imu``.

Writing produces the camera part (``T_imu_cam`` -- identity for
:func:`save_cameras`, the rig's for :func:`camgeo.save_rig` --, ``intrinsics``,
``resolution``, ``vignette`` empty, ``cam_time_offset_ns`` 0); Basalt's VIO also
needs the IMU block, which a camera file does not know.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict

import numpy as np

from . import _base as base

_TYPES = {
    "pinhole": ("pinhole", ()),
    "kb4": ("kannala_brandt", ("k1", "k2", "k3", "k4")),
    "ds": ("double_sphere", ("xi", "alpha")),
    "eucm": ("extended_unified", ("alpha", "beta")),
    "ucm": ("unified", ("alpha",)),
    "fov": ("field_of_view", ("w",)),
    "pinhole-radtan8": ("opencv", ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6")),
}
_BY_MODEL = {v[0]: k for k, v in _TYPES.items()}


def read(path: Path, options: Dict[str, Any]) -> base.Cameras:
    doc = base.load_json(path)
    root = base.get(path, doc, "value0", "<top level>", "mapping")
    intr = base.get(path, root, "intrinsics", "value0", "list")
    res = base.get(path, root, "resolution", "value0", "list of [width, height]")
    if not isinstance(intr, list) or not intr:
        raise base.CameraFileError(path, "expected a non-empty list", "value0/intrinsics")
    if not isinstance(res, list) or len(res) != len(intr):
        raise base.CameraFileError(
            path, f"expected {len(intr)} [width, height] entries (one per camera), got {res!r}", "value0/resolution"
        )
    cams: base.Cameras = {}
    for i, (e, r) in enumerate(zip(intr, res)):
        where = f"value0/intrinsics[{i}]"
        ct = base.get(path, e, "camera_type", where, "string")
        if ct not in _TYPES:
            raise base.CameraFileError(path, f"unsupported camera_type {ct!r}; expected one of {list(_TYPES)}",
                                       f"{where}/camera_type")
        model, extra = _TYPES[ct]
        vals = base.get(path, e, "intrinsics", where, "mapping")
        params = {k: base.number(path, base.get(path, vals, k, f"{where}/intrinsics"), f"{where}/intrinsics/{k}")
                  for k in ("fx", "fy", "cx", "cy", *extra)}
        if not isinstance(r, list) or len(r) != 2:
            raise base.CameraFileError(path, f"expected [width, height], got {r!r}", f"value0/resolution[{i}]")
        w = base.image_side(path, r[0], f"value0/resolution[{i}][0]")
        h = base.image_side(path, r[1], f"value0/resolution[{i}][1]")
        cams[i] = base.build(path, model, w, h, params, where)
    return cams


def _pose(path: Path, d: Any, where: str) -> Any:
    from ..rotation import matrix_from_quaternion

    names = ("px", "py", "pz", "qx", "qy", "qz", "qw")
    v = [base.number(path, base.get(path, d, k, where), f"{where}/{k}") for k in names]
    q = np.array(v[3:])
    big = float(np.abs(q).max())
    n = big * float(np.linalg.norm(q / big)) if 0 < big < np.inf else big  # no overflow for entries near 1e308
    if abs(n - 1.0) > 1e-5:
        raise base.CameraFileError(path, f"quaternion (qx, qy, qz, qw) has norm {n:.6g}, expected 1", where)
    T = np.eye(4)
    T[:3, :3] = matrix_from_quaternion(q[[3, 0, 1, 2]] / n)
    T[:3, 3] = v[:3]
    return base.rigid(path, T, where)


def read_rig(path: Path, options: Dict[str, Any]) -> base.RigData:
    cams = read(path, options)
    root = base.load_json(path)["value0"]
    poses = root.get("T_imu_cam", [])
    if not isinstance(poses, list) or len(poses) not in (0, len(cams)):
        raise base.CameraFileError(path, f"expected {len(cams)} T_imu_cam entries (one per camera)", "value0/T_imu_cam")
    tf = [("imu", f"cam{i}", _pose(path, d, f"value0/T_imu_cam[{i}]")) for i, d in enumerate(poses)]
    return base.RigData({f"cam{i}": c for i, c in cams.items()}, tf)


def _pose_dict(T: Any) -> Dict[str, float]:
    from ..rotation import quaternion_from_matrix

    q = quaternion_from_matrix(np.asarray(T)[:3, :3])  # (w, x, y, z)
    t = np.asarray(T)[:3, 3]
    return {"px": float(t[0]), "py": float(t[1]), "pz": float(t[2]), "qx": float(q[1]), "qy": float(q[2]),
            "qz": float(q[3]), "qw": float(q[0])}


def write_rig(rig: Any, path: Path, options: Dict[str, Any]) -> None:
    imu = options.get("imu", "imu")
    names = list(rig.cameras)
    write({i: rig.cameras[n] for i, n in enumerate(names)}, path, options)
    if imu in rig.frames:
        doc = json.loads(path.read_text(encoding="utf-8"))
        doc["value0"]["T_imu_cam"] = [_pose_dict(rig.transform(imu, n)) for n in names]
        path.write_text(json.dumps(doc, indent=4) + "\n", encoding="utf-8")


def write(cameras: base.Cameras, path: Path, options: Dict[str, Any]) -> None:
    intr, res = [], []
    for key, cam in cameras.items():
        if cam.model not in _BY_MODEL:
            raise base.CameraFileError(
                path, f"Basalt stores {', '.join(_BY_MODEL)}, not {cam.model!r}; fit one first", f"camera {key}"
            )
        ct = _BY_MODEL[cam.model]
        names = ("fx", "fy", "cx", "cy", *_TYPES[ct][1])
        p = cam.params
        if cam.model == "opencv":
            extra = {k: v for k, v in p.items() if k not in names and v != 0.0}
            if extra:
                raise base.CameraFileError(path, f"pinhole-radtan8 cannot store non-zero {extra}", f"camera {key}")
        intr.append({"camera_type": ct, "intrinsics": {n: float(p[n]) for n in names}})
        res.append([int(cam.width), int(cam.height)])
    ident = {"px": 0.0, "py": 0.0, "pz": 0.0, "qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0}
    doc = {
        "value0": {
            "T_imu_cam": [dict(ident) for _ in intr],
            "intrinsics": intr,
            "resolution": res,
            "vignette": [],
            "cam_time_offset_ns": 0,
        }
    }
    path.write_text(json.dumps(doc, indent=4) + "\n", encoding="utf-8")


def _sniff(path: Path, head: bytes) -> bool:
    doc = base.sniff_json(head)
    return isinstance(doc, dict) and isinstance(doc.get("value0"), dict) and "intrinsics" in doc["value0"]


base.register_format(
    base.FileFormat("basalt", "Basalt calibration.json", (), read, write, _sniff, multi=True, models=tuple(_BY_MODEL),
                    read_rig=read_rig, write_rig=write_rig)
)
