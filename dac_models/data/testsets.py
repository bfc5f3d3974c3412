"""DAC's zero-shot test sets, read from their published layouts.

Each adapter yields :class:`~dac_models.data.Sample` views with the dataset's
camera (any ``camgeo`` model), its depth kind (``range`` or ``z``; evaluation
converts to range exactly with :meth:`Sample.to_range`), DAC's depth cap, and,
where DAC's protocol crops the evaluation region, ``meta["eval_mask"]`` (a
boolean ``(H, W)`` mask in the *image's* pixels).  Split files in DAC's format
(``rgb_path depth_path [focal]`` per line, relative to the root) are accepted
everywhere; without one the layout is globbed.

| registry name | camera | depth file | kind | cap (m) |
|---|---|---|---|---|
| ``matterport3d`` | full ERP (Pano3D) | EXR float | range | 80 |
| ``gv2`` | full ERP (Pano3D) | EXR float | range | 80 |
| ``scannetpp`` | Kannala-Brandt (DSLR) | PNG mm | z (rendered) | 40 |
| ``kitti360`` | Mei (fisheye 02/03) | PNG 1/256 m | range (lidar) | 80 |
| ``nyu`` | pinhole | PNG mm | z | 10 |
| ``kitti`` | pinhole (rectified) | PNG 1/256 m | z (lidar) | 80 |

Layouts (relative to the root):

* **Matterport3D / Pano3D-GV2** (Pano3D; DAC ``m3d.py`` / ``gv2.py``, split files
  ``m3d_test.txt`` / ``gv2_test.txt``)::

      <scene>/<n>_spherical_1_emission_center_0.png    RGB, 1024x512 ERP
      <scene>/<n>_spherical_1_depth_center_0.exr       float32 metres, inf = no depth

* **ScanNet++ DSLR** (DAC ``scannetpp_erp.py``, ``scannetpp_tiny_test_easy.txt``)::

      data/<scene>/dslr/resized_images/<DSCxxxxx>.JPG
      data/<scene>/dslr/render_depth/<DSCxxxxx>.png    uint16 z-buffer, millimetres
      data/<scene>/dslr/nerfstudio/transforms.json     OPENCV_FISHEYE intrinsics + poses

  The z-buffer is converted to range with the exact Kannala-Brandt rays (DAC
  uses a lookup table); the nerfstudio pose (OpenGL camera-to-world, world z
  up) gives ``R_gravity_from_cam`` (DAC's optional pitch ``asin(-T[2, 2])``).

* **KITTI-360 fisheye** (DAC ``kitti360_erp.py``, ``kitti360_val_fisheye.txt``)::

      data_2d_raw_subset/<drive>/image_02/data_rgb/<frame>.png     (image_03 too)
      proj_depth/<drive>/image_02/<frame>.png        uint16 lidar range, metres * 256

  Mei cameras from the KITTI-360 calibration (``image_02.yaml`` / ``image_03.yaml``,
  the values DAC hard-codes), principal points used as given (the devkit
  rounds projected coordinates to the nearest integer pixel, i.e. pixel centres
  at integers like OpenCV).

* **NYUv2** (BTS-style test set; DAC ``nyu_erp.py``, ``nyu_test.txt``)::

      <scene>/rgb_<n>.jpg          640x480
      <scene>/sync_depth_<n>.png   uint16 z, millimetres

  Pinhole with DAC's intrinsics (distortion ignored, as DAC does).  Eigen crop
  ``[45:471, 41:601]`` in image pixels (DAC applies the same indices to its ERP
  patch pixels).

* **KITTI Eigen** (DAC ``kitti_erp.py``, ``kitti_eigen_test.txt``)::

      <date>/<drive>/image_02/data/<frame>.png                   (image_03 too)
      <drive>/proj_depth/groundtruth/image_02/<frame>.png        uint16 z, metres * 256
      <date>/calib_cam_to_cam.txt                                optional, P_rect_02/03

  Intrinsics from ``calib_cam_to_cam.txt`` when present, else DAC's per-date
  table.  Garg crop (default) or Eigen crop as fractions of the image size.

Pano3D depth is EXR; OpenCV builds without OpenEXR cannot read it, so a small
reader for scanline EXR (NONE, RLE, ZIPS, ZIP compression; HALF / FLOAT / UINT)
is included (:mod:`dac_models.data.exr`: :func:`read_exr`, :func:`write_exr`).  A ``.npy`` / ``.npz`` file
with the same stem is accepted instead of any depth file.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar, Dict, List, Mapping, Optional, Tuple

import numpy as np

import camgeo

from .datasets.base import (
    DatasetAdapter,
    drop_missing,
    existing_depth_file,
    read_split_file,
    register_dataset,
)
from .exr import read_exr, write_exr
from .io import (
    DatasetFormatError,
    DatasetNotFoundError,
    read_depth_array,
    read_json,
    read_rgb,
    require_dir,
)
from .sample import Sample

__all__ = [
    "Pano3DDataset",
    "Matterport3DDataset",
    "GibsonV2Dataset",
    "ScanNetPPDataset",
    "KITTI360Dataset",
    "NYUv2Dataset",
    "KITTIDataset",
    "TEST_SETS",
    "read_exr",
    "write_exr",
    "crop_mask",
    "KITTI360_CAMERAS",
    "NYU_INTRINSICS",
    "KITTI_INTRINSICS",
]

#: Registry names of the test sets, in the order of the paper's tables.
TEST_SETS = ("matterport3d", "gv2", "scannetpp", "kitti360", "nyu", "kitti")

def _read_depth(path: Path, scale: Optional[float]) -> np.ndarray:
    """Depth in metres from EXR / PNG (divided by ``scale``) / NPY / NPZ; a missing file
    may be replaced by a ``.npy`` / ``.npz`` of the same stem."""
    found = existing_depth_file(path)
    if found is None:
        raise DatasetNotFoundError(f"depth file {str(path)!r} does not exist")
    path = found
    if path.suffix.lower() == ".exr":
        return read_exr(path)
    return read_depth_array(path, scale=scale)


# ------------------------------------------------------------------- crops
def crop_mask(height: int, width: int, crop: Optional[str]) -> Optional[np.ndarray]:
    """The evaluation crop of a perspective test set, ``None`` for no crop.

    Args:
        height: image height.
        width: image width.
        crop: ``"eigen_nyu"`` (NYUv2 ``[45:471, 41:601]`` on 480x640), ``"garg"``
            or ``"eigen"`` (KITTI fractions: rows ``0.40810811..0.99189189`` /
            ``0.3324324..0.91351351`` of the height, columns
            ``0.03594771..0.96405229`` of the width, truncated to integers like DAC)
            or ``None``.

    Returns:
        Boolean ``(height, width)`` mask or ``None``.
    """
    if crop is None or crop == "":
        return None
    m = np.zeros((height, width), dtype=bool)
    if crop == "eigen_nyu":
        if (height, width) != (480, 640):
            raise ValueError(f"the NYU Eigen crop is defined on 640x480 images, got {width}x{height}")
        m[45:471, 41:601] = True
    elif crop in ("garg", "eigen"):
        r0, r1 = (0.40810811, 0.99189189) if crop == "garg" else (0.3324324, 0.91351351)
        m[int(r0 * height) : int(r1 * height), int(0.03594771 * width) : int(0.96405229 * width)] = True
    else:
        raise ValueError(f"crop must be 'eigen_nyu', 'garg', 'eigen' or None, got {crop!r}")
    return m


# ----------------------------------------------------------------- helpers
class _TestSet(DatasetAdapter):
    """Shared constructor: root, optional split file, cap override."""

    def _init_common(self, root: Any, depth_cap: Optional[float], strict: bool = False, *,
                     depth_scale: Optional[float] = None, crop: Optional[str] = None,
                     crops: Tuple[Optional[str], ...] = (None,)) -> None:
        """The checks every test set shares: root, cap, and (where the set has them) the PNG
        ``depth_scale`` and the ``crop``, one of ``crops``."""
        self.root = require_dir(root, f"{type(self).__name__} root")
        self.strict = bool(strict)
        self.cap = float(depth_cap) if depth_cap is not None else float(self.depth_cap)
        if not (math.isfinite(self.cap) and self.cap > 0):
            raise ValueError(f"depth_cap must be finite and > 0, got {depth_cap}")
        if depth_scale is not None:
            if not (math.isfinite(float(depth_scale)) and depth_scale > 0):
                raise ValueError(f"depth_scale must be finite and > 0, got {depth_scale}")
            self.depth_scale = float(depth_scale)
        if crop not in crops:
            raise ValueError(f"crop must be {' or '.join(repr(c) for c in crops)}, got {crop!r}")
        self.crop = crop

    def _records(self, split: Optional[Any], discover: Any) -> List[Tuple[Path, Path]]:
        if split is not None:
            sp = Path(split)
            if not sp.is_absolute() and not sp.is_file():
                sp = self.root / sp
            rows = read_split_file(sp, self.root)
            recs = [(Path(r[0].lstrip("/")), Path(r[1].lstrip("/"))) for r in rows]
        else:
            recs = discover()
        recs = drop_missing(type(self).__name__, recs, self._missing, self.strict)
        if not recs:
            raise DatasetNotFoundError(f"{type(self).__name__}: no views found under {str(self.root)!r}")
        return recs

    def _missing(self, record: Tuple[Path, Path]) -> Optional[str]:
        """The first missing file of a view (RGB, then depth or its ``.npy`` / ``.npz`` sibling)."""
        rgb, dep = self.root / record[0], self.root / record[1]
        if not rgb.is_file():
            return str(rgb)
        if existing_depth_file(dep) is None:
            return str(dep)
        return None

    def _finish(self, image: np.ndarray, depth: np.ndarray, kind: str, camera: camgeo.CameraModel, rgb: Path, dpath: Path,
                R: Optional[np.ndarray] = None, crop: Optional[np.ndarray] = None,
                extra: Optional[Mapping[str, Any]] = None) -> Sample:
        h, w = image.shape[:2]
        if depth.shape != (h, w):
            raise DatasetFormatError(f"depth {str(dpath)!r} is {depth.shape}, image {str(rgb)!r} is {(h, w)}")
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(depth) & (depth > 0)
        depth = np.where(valid, depth, np.float32(0)).astype(np.float32)
        meta: Dict[str, Any] = {"image_path": str(rgb), "depth_path": str(dpath), "gravity_known": R is not None}
        if crop is not None:
            meta["eval_mask"] = crop
        if extra:
            meta.update(extra)
        return self.make_sample(image, depth, kind, valid, camera, R, meta)


# ------------------------------------------------------------------- Pano3D
class Pano3DDataset(_TestSet):
    """Pano3D 360 panoramas (Matterport3D / GibsonV2 renders): full ERP, EXR range.

    Args:
        root: dataset root (``<scene>/<n>_..._emission_...png`` below it).
        split: optional DAC split file (``m3d_test.txt`` / ``gv2_test.txt``).
        depth_cap: cap override (DAC: 80 m).
        strict: raise when a view has a missing file (default: skip it; a warning counts them).
    """

    depth_cap: ClassVar[float] = 80.0

    def __init__(self, root: Any, split: Optional[Any] = None, depth_cap: Optional[float] = None,
                 strict: bool = False) -> None:
        self._init_common(root, depth_cap, strict)
        self.records = self._records(split, self._discover)

    @staticmethod
    def depth_name(rgb_name: str) -> str:
        """``0_spherical_1_emission_center_0.png`` -> ``0_spherical_1_depth_center_0.exr``."""
        if "_emission_" not in rgb_name:
            raise DatasetFormatError(f"Pano3D RGB file {rgb_name!r} has no '_emission_' in its name")
        return str(Path(rgb_name.replace("_emission_", "_depth_")).with_suffix(".exr"))

    def _discover(self) -> List[Tuple[Path, Path]]:
        out = []
        for p in sorted(self.root.glob("*/*_emission_*.png")):
            rel = p.relative_to(self.root)
            out.append((rel, rel.parent / self.depth_name(rel.name)))
        return out

    def load(self, record: Tuple[Path, Path]) -> Sample:
        """Read one panorama (invalid: inf / NaN / 0 depth)."""
        rgb, dep = self.root / record[0], self.root / record[1]
        image = read_rgb(rgb)
        h, w = image.shape[:2]
        if w != 2 * h:
            raise DatasetFormatError(f"Pano3D image {str(rgb)!r} is {w}x{h}, not a full 2:1 ERP")
        depth = _read_depth(dep, None)
        return self._finish(image, depth, "range", camgeo.Equirectangular.full(h), rgb, dep)


@register_dataset("matterport3d")
class Matterport3DDataset(Pano3DDataset):
    """Matterport3D test panoramas of Pano3D (DAC ``m3d_test.txt``)."""

    name = "matterport3d"


@register_dataset("gv2")
class GibsonV2Dataset(Pano3DDataset):
    """Pano3D GibsonV2 test panoramas (DAC ``gv2_test.txt``)."""

    name = "gv2"


# ---------------------------------------------------------------- ScanNet++
# OpenGL camera (x right, y up, z back) -> OpenCV camera
_GL_FROM_CV = np.diag([1.0, -1.0, -1.0])
# world (z up) -> gravity frame (y down)
_GRAVITY_FROM_ZUP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])


def _orthonormal(M: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(M)
    R = u @ vt
    if np.linalg.det(R) < 0:
        u[:, -1] *= -1
        R = u @ vt
    return R


@register_dataset("scannetpp")
class ScanNetPPDataset(_TestSet):
    """ScanNet++ DSLR fisheye images with rendered z-buffer depth (Kannala-Brandt camera).

    Args:
        root: dataset root (``data/<scene>/dslr/...`` below it).
        split: optional DAC split file (``scannetpp_tiny_test_easy.txt``).
        depth_scale: PNG units per metre (1000).
        depth_cap: cap override (DAC: 40 m).
        strict: raise when a view has a missing file (default: skip it; a warning counts them).
    """

    name = "scannetpp"
    depth_cap: ClassVar[float] = 40.0

    def __init__(self, root: Any, split: Optional[Any] = None, depth_scale: float = 1000.0,
                 depth_cap: Optional[float] = None, strict: bool = False) -> None:
        self._init_common(root, depth_cap, strict, depth_scale=depth_scale)
        self.records = self._records(split, self._discover)
        self._scenes: Dict[Path, Tuple[Any, Dict[str, np.ndarray]]] = {}

    def _discover(self) -> List[Tuple[Path, Path]]:
        out = []
        for p in sorted(self.root.glob("data/*/dslr/resized_images/*")):
            if p.suffix.lower() not in (".jpg", ".jpeg", ".png"):
                continue
            rel = p.relative_to(self.root)
            out.append((rel, rel.parent.parent / "render_depth" / (p.stem + ".png")))
        return out

    def _scene(self, dslr: Path) -> Tuple[Any, Dict[str, np.ndarray]]:
        if dslr not in self._scenes:
            tf = dslr / "nerfstudio" / "transforms.json"
            doc = read_json(tf, "ScanNet++ transforms.json")
            cams = camgeo.load_cameras(tf, format="nerfstudio")
            poses: Dict[str, np.ndarray] = {}
            for key in ("frames", "test_frames"):
                for f in doc.get(key, []) or []:
                    if isinstance(f, dict) and "file_path" in f and "transform_matrix" in f:
                        poses[Path(str(f["file_path"])).name] = np.asarray(f["transform_matrix"], dtype=np.float64)
            self._scenes[dslr] = (cams, poses)
        return self._scenes[dslr]

    def load(self, record: Tuple[Path, Path]) -> Sample:
        """Read one DSLR view: KB camera from transforms.json, z-depth (mm), gravity from the pose."""
        rgb, dep = self.root / record[0], self.root / record[1]
        dslr = rgb.parent.parent
        cams, poses = self._scene(dslr)
        cam = cams.get("camera") if "camera" in cams else next(
            (c for k, c in cams.items() if Path(str(k)).name == rgb.name), None)
        if cam is None:
            raise DatasetFormatError(f"{str(dslr / 'nerfstudio' / 'transforms.json')!r} has no camera for {rgb.name!r}")
        image = read_rgb(rgb)
        if cam.size != (image.shape[1], image.shape[0]):
            raise DatasetFormatError(
                f"transforms.json camera is {cam.width}x{cam.height} but {str(rgb)!r} is "
                f"{image.shape[1]}x{image.shape[0]}"
            )
        depth = _read_depth(dep, self.depth_scale)
        R = None
        T = poses.get(rgb.name)
        if T is not None:
            if T.shape != (4, 4) or not np.all(np.isfinite(T)):
                raise DatasetFormatError(f"transform_matrix of {rgb.name!r} must be a finite 4x4 matrix")
            R = _GRAVITY_FROM_ZUP @ _orthonormal(T[:3, :3]) @ _GL_FROM_CV
        return self._finish(image, depth, "z", cam, rgb, dep, R=R, extra={"scene": dslr.parent.name})


# ---------------------------------------------------------------- KITTI-360
#: KITTI-360 fisheye calibration (``image_02.yaml`` / ``image_03.yaml``; DAC ``kitti360_erp.py``).
KITTI360_CAMERAS: Dict[str, Dict[str, float]] = {
    "image_02": {
        "fx": 1.3363220825849971e03, "fy": 1.3357883350012958e03,
        "cx": 7.1694323510126321e02, "cy": 7.0576498308221585e02,
        "xi": 2.2134047507854890e00, "k1": 1.6798235660113681e-02, "k2": 1.6548773243373522e00,
        "p1": 4.2223943394772046e-04, "p2": 4.2462134260997584e-04,
    },
    "image_03": {
        "fx": 1.4854388981875156e03, "fy": 1.4849477411748708e03,
        "cx": 6.9888316784030962e02, "cy": 6.9814541887723055e02,
        "xi": 2.5535139132482758e00, "k1": 4.9370396274089505e-02, "k2": 4.5068455478645308e00,
        "p1": 1.3477698472982495e-03, "p2": -7.0340482615055284e-04,
    },
}


@register_dataset("kitti360")
class KITTI360Dataset(_TestSet):
    """KITTI-360 fisheye images (Mei camera) with projected lidar depth.

    Args:
        root: dataset root (``data_2d_raw*/<drive>/image_0X/data_rgb`` and ``proj_depth`` below it).
        split: optional DAC split file (``kitti360_val_fisheye.txt``).
        cameras: override ``{"image_02": camgeo camera, "image_03": ...}`` (default:
            :data:`KITTI360_CAMERAS` at the image's size).
        depth_scale: PNG units per metre (256).
        depth_kind: what the depth PNGs hold; DAC's are lidar *range* (``"range"``).
        depth_cap: cap override (DAC: 80 m).
        strict: raise when a view has a missing file (default: skip it; a warning counts them).
    """

    name = "kitti360"
    depth_cap: ClassVar[float] = 80.0

    def __init__(self, root: Any, split: Optional[Any] = None, cameras: Optional[Mapping[str, Any]] = None,
                 depth_scale: float = 256.0, depth_kind: str = "range", depth_cap: Optional[float] = None,
                 strict: bool = False) -> None:
        self._init_common(root, depth_cap, strict, depth_scale=depth_scale)
        if depth_kind not in ("range", "z"):
            raise ValueError(f"depth_kind must be 'range' or 'z', got {depth_kind!r}")
        self.depth_kind_ = depth_kind
        self.cameras = dict(cameras or {})
        self.records = self._records(split, self._discover)

    def _discover(self) -> List[Tuple[Path, Path]]:
        out = []
        for p in sorted(self.root.glob("data_2d_raw*/*/image_0[23]/data_rgb/*.png")):
            rel = p.relative_to(self.root)
            drive, cam = rel.parts[1], rel.parts[2]
            out.append((rel, Path("proj_depth", drive, cam, p.name)))
        return out

    def load(self, record: Tuple[Path, Path]) -> Sample:
        """Read one fisheye view with its Mei camera."""
        rgb, dep = self.root / record[0], self.root / record[1]
        cam_name = next((c for c in ("image_02", "image_03") if c in record[0].parts), None)
        if cam_name is None:
            raise DatasetFormatError(f"KITTI-360 image path {str(record[0])!r} names neither image_02 nor image_03")
        image = read_rgb(rgb)
        h, w = image.shape[:2]
        cam = self.cameras.get(cam_name)
        if cam is None:
            cam = camgeo.Mei(width=w, height=h, **KITTI360_CAMERAS[cam_name])
        depth = _read_depth(dep, self.depth_scale)
        return self._finish(image, depth, self.depth_kind_, cam, rgb, dep, extra={"camera_name": cam_name})


# --------------------------------------------------------------------- NYU
#: NYUv2 RGB intrinsics as DAC uses them (fx, fy, cx, cy; distortion ignored).
NYU_INTRINSICS = (5.1885790117450188e02, 5.1946961112127485e02, 3.2558244941119034e02, 2.5373616633400465e02)


@register_dataset("nyu")
class NYUv2Dataset(_TestSet):
    """NYUv2 Eigen test split (654 views) in the BTS/DAC layout.

    Args:
        root: dataset root (``<scene>/rgb_<n>.jpg`` + ``sync_depth_<n>.png``).
        split: optional DAC split file (``nyu_test.txt``).
        crop: ``"eigen"`` (default) or ``None``.
        depth_scale: PNG units per metre (1000).
        depth_cap: cap override (DAC: 10 m).
        strict: raise when a view has a missing file (default: skip it; a warning counts them).
    """

    name = "nyu"
    depth_cap: ClassVar[float] = 10.0

    def __init__(self, root: Any, split: Optional[Any] = None, crop: Optional[str] = "eigen",
                 depth_scale: float = 1000.0, depth_cap: Optional[float] = None, strict: bool = False) -> None:
        self._init_common(root, depth_cap, strict, depth_scale=depth_scale, crop=crop, crops=("eigen", None))
        self.records = self._records(split, self._discover)

    def _discover(self) -> List[Tuple[Path, Path]]:
        out = []
        for p in sorted(self.root.glob("*/rgb_*.jpg")):
            rel = p.relative_to(self.root)
            out.append((rel, rel.parent / ("sync_depth_" + p.stem[len("rgb_"):] + ".png")))
        return out

    def load(self, record: Tuple[Path, Path]) -> Sample:
        """Read one view (z-depth, mm) with DAC's pinhole intrinsics and the Eigen crop."""
        rgb, dep = self.root / record[0], self.root / record[1]
        image = read_rgb(rgb)
        h, w = image.shape[:2]
        fx, fy, cx, cy = NYU_INTRINSICS
        cam = camgeo.Pinhole(width=w, height=h, fx=fx, fy=fy, cx=cx, cy=cy)
        depth = _read_depth(dep, self.depth_scale)
        crop = crop_mask(h, w, "eigen_nyu") if self.crop == "eigen" else None
        return self._finish(image, depth, "z", cam, rgb, dep, crop=crop, extra={"crop": self.crop})


# ------------------------------------------------------------------- KITTI
#: KITTI rectified colour-camera intrinsics per recording date (DAC ``kitti_erp.py``): fx, fy, cx, cy.
KITTI_INTRINSICS: Dict[str, Tuple[float, float, float, float]] = {
    "2011_09_26": (7.215377e02, 7.215377e02, 6.095593e02, 1.728540e02),
    "2011_09_28": (7.070493e02, 7.070493e02, 6.040814e02, 1.805066e02),
    "2011_09_29": (7.183351e02, 7.183351e02, 6.003891e02, 1.815122e02),
    "2011_09_30": (7.070912e02, 7.070912e02, 6.018873e02, 1.831104e02),
    "2011_10_03": (7.188560e02, 7.188560e02, 6.071928e02, 1.852157e02),
}


def _kitti_calib(path: Path, cam: str) -> Optional[Tuple[float, float, float, float]]:
    """``fx, fy, cx, cy`` from ``P_rect_0X`` of a ``calib_cam_to_cam.txt`` (``None`` if absent)."""
    if not path.is_file():
        return None
    key = "P_rect_" + cam[-2:] + ":"
    for line in path.read_text(encoding="utf-8", errors="replace").splitlines():
        if line.startswith(key):
            try:
                vals = [float(v) for v in line[len(key):].split()]
            except ValueError:
                raise DatasetFormatError(f"{str(path)!r}: {key} is not a list of numbers") from None
            if len(vals) != 12:
                raise DatasetFormatError(f"{str(path)!r}: {key} must have 12 values, got {len(vals)}")
            return vals[0], vals[5], vals[2], vals[6]
    raise DatasetFormatError(f"{str(path)!r} has no {key[:-1]} line")


@register_dataset("kitti")
class KITTIDataset(_TestSet):
    """KITTI Eigen test split with the annotated (``proj_depth/groundtruth``) depth.

    Args:
        root: dataset root (raw ``<date>/<drive>/image_0X/data`` and ``<drive>/proj_depth`` below it).
        split: optional DAC split file (``kitti_eigen_test.txt``).
        crop: ``"garg"`` (default, DAC's R101 config), ``"eigen"`` or ``None``.
        depth_scale: PNG units per metre (256).
        depth_cap: cap override (DAC: 80 m).
        strict: raise when a view has a missing file (default: skip it; a warning counts them).
    """

    name = "kitti"
    depth_cap: ClassVar[float] = 80.0

    def __init__(self, root: Any, split: Optional[Any] = None, crop: Optional[str] = "garg",
                 depth_scale: float = 256.0, depth_cap: Optional[float] = None, strict: bool = False) -> None:
        self._init_common(root, depth_cap, strict, depth_scale=depth_scale, crop=crop,
                          crops=("garg", "eigen", None))
        self.records = self._records(split, self._discover)

    def _discover(self) -> List[Tuple[Path, Path]]:
        out = []
        for p in sorted(self.root.glob("*/*/image_0[23]/data/*.png")):
            rel = p.relative_to(self.root)
            drive, cam = rel.parts[1], rel.parts[2]
            out.append((rel, Path(drive, "proj_depth", "groundtruth", cam, p.name)))
        return out

    def load(self, record: Tuple[Path, Path]) -> Sample:
        """Read one view (z-depth / 256) with its rectified pinhole camera and the crop."""
        rel = record[0]
        rgb, dep = self.root / rel, self.root / record[1]
        if len(rel.parts) < 3:
            raise DatasetFormatError(f"KITTI image path {str(rel)!r} is not <date>/<drive>/image_0X/data/<frame>")
        date, cam_name = rel.parts[0], rel.parts[2]
        image = read_rgb(rgb)
        h, w = image.shape[:2]
        K = _kitti_calib(self.root / date / "calib_cam_to_cam.txt", cam_name)
        if K is None:
            if date not in KITTI_INTRINSICS:
                raise DatasetFormatError(
                    f"no {str(self.root / date / 'calib_cam_to_cam.txt')!r} and no built-in intrinsics for {date!r}"
                )
            K = KITTI_INTRINSICS[date]
        fx, fy, cx, cy = K
        cam = camgeo.Pinhole(width=w, height=h, fx=fx, fy=fy, cx=cx, cy=cy)
        depth = _read_depth(dep, self.depth_scale)
        return self._finish(image, depth, "z", cam, rgb, dep, crop=crop_mask(h, w, self.crop),
                            extra={"crop": self.crop})

