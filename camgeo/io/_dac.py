"""Depth Any Camera (DAC) sample JSON (``demo/input/*_sample.json`` in the official
repository): the camera is ``cam_params``.

``camera_model`` is one of ``PINHOLE`` (fx, fy, cx, cy), ``OPENCV_FISHEYE``
(``fl_x``, ``fl_y``, cx, cy, k1..k4 -- nerfstudio names), ``MEI`` (fx, fy, cx, cy,
xi, k1, k2, p1, p2) or ``ERP`` (no parameters: a full equirectangular image).
``cam_params["dataset"]`` is required by DAC's own code (it picks a code path by
dataset name); camgeo ignores it on reading and writes ``"camgeo"`` unless
``dataset=`` is given.

The sample holds **no image size**: DAC reads it from ``image_filename``.  camgeo
takes it from (in this order) ``image_size=(width, height)``, the keys
``image_width`` / ``image_height`` (written by camgeo; DAC ignores them), or the
header of ``image_filename`` resolved against the JSON's folder, its parent
folders and the working directory.  Nothing is guessed.

Pixel centres: DAC's tooling is corner-based -- its fisheye lookup tables are
built at ``index + 0.5`` and its warp maps ``u = W/2`` to the image centre (and
the ScanNet++ intrinsics come from nerfstudio files) -- so ``cx = cx_dac - 0.5``
(``cy`` likewise) on reading and ``+ 0.5`` on writing.  DAC's MEI applies the
tangential terms after the radial ones (KITTI-360 devkit order); camgeo's Mei
follows ``cv2.omnidir``; the two agree to first order in p1, p2 (negligible for
KITTI-360's p ~ 4e-4).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

from . import _base as base

_FIELDS = {
    "PINHOLE": ("pinhole", {"fx": "fx", "fy": "fy", "cx": "cx", "cy": "cy"}),
    "OPENCV_FISHEYE": (
        "kannala_brandt",
        {"fl_x": "fx", "fl_y": "fy", "cx": "cx", "cy": "cy", "k1": "k1", "k2": "k2", "k3": "k3", "k4": "k4"},
    ),
    "MEI": (
        "mei",
        {"fx": "fx", "fy": "fy", "cx": "cx", "cy": "cy", "xi": "xi", "k1": "k1", "k2": "k2", "p1": "p1", "p2": "p2"},
    ),
}


def _image_size_from_file(path: Path, name: str) -> Optional[Tuple[int, int]]:
    cand = Path(name)
    tries = [cand] if cand.is_absolute() else [d / cand for d in (path.parent, *path.parent.parents)] + [cand]
    for p in tries:
        if p.is_file():
            try:
                import cv2
            except ImportError:
                raise base.CameraFileError(path, f"reading the size of {p} needs OpenCV; pass image_size=(w, h)") from None
            img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
            if img is None:
                raise base.CameraFileError(path, f"cannot read image {p} to get the image size", "image_filename")
            return int(img.shape[1]), int(img.shape[0])
    return None


def read(path: Path, options: Dict[str, Any]) -> base.Cameras:
    doc = base.load_json(path)
    cp = base.get(path, doc, "cam_params", "<top level>", "mapping")
    model = base.get(path, cp, "camera_model", "cam_params", "PINHOLE | OPENCV_FISHEYE | MEI | ERP")
    size = options.get("image_size")
    if size is not None:
        w, h = int(size[0]), int(size[1])
    elif "image_width" in doc or "image_height" in doc:
        w = base.image_side(path, base.get(path, doc, "image_width", "<top level>", "integer"), "image_width")
        h = base.image_side(path, base.get(path, doc, "image_height", "<top level>", "integer"), "image_height")
    else:
        name = doc.get("image_filename")
        found = _image_size_from_file(path, name) if isinstance(name, str) else None
        if found is None:
            raise base.CameraFileError(
                path,
                "a DAC sample has no image size and its image_filename "
                f"{name!r} was not found next to it; pass image_size=(width, height) "
                "(CLI: --image-size WxH) or add image_width / image_height",
            )
        w, h = found
    if model == "ERP":
        if w != 2 * h:
            raise base.CameraFileError(path, f"an ERP sample must be a full panorama (width = 2 * height), got {w}x{h}")
        from ..cameras.equirectangular import Equirectangular

        return {"camera": Equirectangular.full(h)}
    if model not in _FIELDS:
        raise base.CameraFileError(
            path, f"unknown camera_model {model!r}; expected PINHOLE, OPENCV_FISHEYE, MEI or ERP", "cam_params/camera_model"
        )
    cg, keys = _FIELDS[model]
    params = {dst: base.number(path, base.get(path, cp, src, "cam_params"), f"cam_params/{src}") for src, dst in keys.items()}
    params["cx"] -= 0.5
    params["cy"] -= 0.5
    return {"camera": base.build(path, cg, w, h, params, "cam_params")}


def write(cameras: base.Cameras, path: Path, options: Dict[str, Any]) -> None:
    if len(cameras) != 1:
        raise base.CameraFileError(path, f"a DAC sample holds one camera, got {len(cameras)}")
    cam = next(iter(cameras.values()))
    p = cam.params
    cp: Dict[str, Any] = {"dataset": options.get("dataset", "camgeo")}
    if cam.model == "equirectangular":
        from ..cameras.equirectangular import Equirectangular

        if cam != Equirectangular.full(cam.height):
            raise base.CameraFileError(path, "DAC's ERP camera is a full panorama (Equirectangular.full); this one is not")
        cp["camera_model"] = "ERP"
    else:
        match = [k for k, (cg, _) in _FIELDS.items() if cg == cam.model]
        if not match:
            raise base.CameraFileError(
                path, f"DAC samples store pinhole, kannala_brandt, mei or a full equirectangular, not {cam.model!r}"
            )
        model = match[0]
        for src, dst in _FIELDS[model][1].items():
            cp[src] = p[dst] + (0.5 if dst in ("cx", "cy") else 0.0)
        cp["camera_model"] = model
    doc = {"cam_params": cp, "image_width": cam.width, "image_height": cam.height, "erp": cam.model == "equirectangular"}
    path.write_text(json.dumps(doc, indent=4) + "\n", encoding="utf-8")


def _sniff(path: Path, head: bytes) -> bool:
    doc = base.sniff_json(head)
    return isinstance(doc, dict) and isinstance(doc.get("cam_params"), dict)


base.register_format(
    base.FileFormat(
        "dac", "Depth Any Camera sample JSON (cam_params)", (), read, write, _sniff,
        models=("pinhole", "kannala_brandt", "mei", "equirectangular"),
    )
)
