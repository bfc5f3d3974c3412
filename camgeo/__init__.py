"""camgeo -- camera geometry for every lens: exact projection and inverse over the
whole valid sphere, NumPy and Torch from one implementation, ERP patches,
warping between cameras, depth conversions and camera files.

``import camgeo`` needs NumPy only; Torch, OpenCV and SciPy are used when present
and imported lazily where needed.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from ._lookup import lazy_exports

if TYPE_CHECKING:  # what type checkers and editors see of the camera API served lazily below
    from .cameras import *  # noqa: F403
    from .cameras.division import Division as Division
    from .cameras.equirectangular import Equirectangular as Equirectangular
    from .cameras.field_of_view import FieldOfView as FieldOfView
    from .cameras.fisheye624 import Fisheye624 as Fisheye624
    from .cameras.kannala_brandt import KannalaBrandt as KannalaBrandt
    from .cameras.opencv import OpenCV as OpenCV
    from .cameras.pinhole import Pinhole as Pinhole
    from .cameras.thin_prism import ThinPrismFisheye as ThinPrismFisheye
    from .cameras.unified import DoubleSphere as DoubleSphere
    from .cameras.unified import ExtendedUnified as ExtendedUnified
    from .cameras.unified import Mei as Mei
    from .cameras.unified import UnifiedCamera as UnifiedCamera

__version__ = "0.1.0"

# Public names, served lazily: name -> the module that defines it (relative to camgeo).
_LAZY = {
    # the camera API (camgeo.cameras.__all__) and every built-in camera class by its class name
    # (tests/test_import.py checks this list against the model registry)
    "CameraModel": "cameras.base",
    "FovExtent": "cameras.base",
    "INVALID_PIXEL": "cameras.base",
    "camera_from_dict": "cameras.base",
    "list_camera_models": "cameras.base",
    "model_class": "cameras.base",
    "register_model": "cameras.base",
    "stack": "cameras.base",
    "Pinhole": "cameras.pinhole",
    "OpenCV": "cameras.opencv",
    "Division": "cameras.division",
    "KannalaBrandt": "cameras.kannala_brandt",
    "ThinPrismFisheye": "cameras.thin_prism",
    "Fisheye624": "cameras.fisheye624",
    "FieldOfView": "cameras.field_of_view",
    "UnifiedCamera": "cameras.unified",
    "Mei": "cameras.unified",
    "ExtendedUnified": "cameras.unified",
    "DoubleSphere": "cameras.unified",
    "Equirectangular": "cameras.equirectangular",
    "from_colmap": "colmap",
    "to_colmap": "colmap",
    # rotations
    "rotation_x": "rotation",
    "rotation_y": "rotation",
    "rotation_z": "rotation",
    "rotation_from_pitch_roll": "rotation",
    "pitch_roll_from_rotation": "rotation",
    "rotation_from_yaw_pitch_roll": "rotation",
    "yaw_pitch_roll_from_rotation": "rotation",
    "rotation_from_rotvec": "rotation",
    # warping and ERP
    "warp": "warping.core",
    "warp_depth": "warping.core",
    "Warper": "warping.core",
    "sampling_map": "warping.core",
    "WarpMaps": "maps",
    "image_to_erp": "erp",
    "depth_to_erp": "erp",
    "erp_to_image": "erp",
    "erp_depth_to_image": "erp",
    "fov_alignment_scale": "erp",
    "patch_for_camera": "erp",
    "patch_window": "erp",
    "PatchWindow": "erp",
    "TangentAugmentation": "erp",
    "ErpView": "warping.view",
    # depth and points
    "z_to_range": "depth",
    "range_to_z": "depth",
    "points_from_depth": "depth",
    "canonical_focal_depth": "depth",
    "resize_depth_scale": "depth",
    "erp_virtual_focal": "depth",
    "save_ply": "pointcloud",
    "load_ply": "pointcloud",
    # files
    "load_camera": "io",
    "load_cameras": "io",
    "save_camera": "io",
    "save_cameras": "io",
    "camera_from_exif": "io.exif",
    "read_exif": "io.exif",
    "Rig": "rig",
    "load_rig": "rig",
    "save_rig": "rig",
    # cameras from images: fitting, boards, calibration, gravity
    "fit": "calib.fitting",
    "fit_points": "calib.fitting",
    "FitResult": "calib.fitting",
    "FitWarning": "calib.fitting",
    "EstimationError": "calib.errors",
    "CalibrationWarning": "calib.errors",
    "Board": "calib.board",
    "Detection": "calib.board",
    "load_board": "calib.board",
    "calibrate": "calib.calibrate",
    "calibrate_rig": "calib.calibrate",
    "compare_models": "calib.calibrate",
    "CalibrationResult": "calib.calibrate",
    "estimate_gravity": "calib.gravity",
    "GravityEstimate": "calib.gravity",
    "self_calibrate": "calib.selfcal",
    "SelfCalibrationResult": "calib.selfcal",
    "detect_image_circle": "calib.circle",
    "ImageCircle": "calib.circle",
}

__all__ = list(_LAZY)


#: Subpackages reachable as attributes without an explicit import (``camgeo.io.CameraFileError``).
_SUBMODULES = ("io", "rig", "cameras", "erp", "warping", "maps", "depth", "rotation", "colmap", "fitting", "calib",
               "pointcloud")


__getattr__, __dir__ = lazy_exports(__name__, _LAZY, _SUBMODULES)
