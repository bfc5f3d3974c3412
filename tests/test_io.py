"""Camera files: round trips for every format x model, foreign files written the way
their own tools write them, content detection and error messages."""

from __future__ import annotations

import json
import math
import struct

import numpy as np
import pytest
from conftest import assert_file_error
from hypothesis import given, settings
from hypothesis import strategies as st

import camgeo
from camgeo.io import CameraFileError, detect_format, load_camera, load_cameras, save_camera, save_cameras

cv2 = pytest.importorskip("cv2")

# one representative camera per model (non-trivial values in every parameter)
W, H = 752, 480
BASE = dict(width=W, height=H, fx=349.75, fy=348.72, cx=365.89, cy=249.33)
CAMS = {
    "pinhole": lambda: camgeo.Pinhole(**BASE),
    "opencv5": lambda: camgeo.OpenCV(**BASE, k1=-0.28, k2=0.07, p1=1.9e-4, p2=1.7e-5, k3=-0.004),
    "opencv4": lambda: camgeo.OpenCV(**BASE, k1=-0.28, k2=0.07, p1=1.9e-4, p2=1.7e-5),
    "opencv8": lambda: camgeo.OpenCV(**BASE, k1=-0.1, k2=0.01, p1=1e-3, p2=-2e-3, k3=-1e-3, k4=0.01, k5=0.001,
                                     k6=1e-4),
    "opencv14": lambda: camgeo.OpenCV(**BASE, k1=-0.1, k2=0.01, p1=1e-3, p2=-2e-3, k3=-1e-3, k4=0.01, k5=0.001,
                                      k6=1e-4, s1=1e-3, s2=-1e-4, s3=2e-3, s4=1e-4, tau_x=1e-3, tau_y=-2e-3),
    "kannala_brandt": lambda: camgeo.KannalaBrandt(**BASE, k1=-0.0132, k2=0.0031, k3=-0.0012, k4=1.5e-4),
    "mei": lambda: camgeo.Mei(**{**BASE, "fx": 700.1, "fy": 699.4}, xi=1.2, k1=-0.05, k2=0.01, p1=3e-4, p2=-2e-4),
    "mei_nodist": lambda: camgeo.Mei(**{**BASE, "fx": 700.1, "fy": 699.4}, xi=1.2),
    "unified": lambda: camgeo.UnifiedCamera(**BASE, alpha=0.61),
    "extended_unified": lambda: camgeo.ExtendedUnified(**BASE, alpha=0.59, beta=1.13),
    "double_sphere": lambda: camgeo.DoubleSphere(**BASE, xi=-0.24, alpha=0.567),
    "field_of_view": lambda: camgeo.FieldOfView(**BASE, w=0.93),
    "division": lambda: camgeo.Division(**BASE, k=-0.12),
    "thin_prism_fisheye": lambda: camgeo.ThinPrismFisheye(**BASE, k1=0.01, k2=-0.002, p1=1e-4, p2=-1e-4,
                                                          k3=1e-4, k4=-1e-5, sx1=2e-4, sy1=-1e-4),
    "fisheye624": lambda: camgeo.Fisheye624(**BASE, k0=0.02, k1=-0.01, k2=0.002, k3=-1e-4, k4=1e-5, k5=-1e-6,
                                            p0=1e-4, p1=-2e-4, s0=1e-4, s1=-1e-5, s2=2e-4, s3=1e-5),
    "equirectangular": lambda: camgeo.Equirectangular.full(240),
}

# format -> (extension, names of CAMS it stores)
SUPPORTED = {
    "camgeo-json": (".json", list(CAMS)),
    "camgeo-yaml": (".yaml", list(CAMS)),
    "colmap-text": (".txt", ["pinhole", "opencv4", "opencv8", "kannala_brandt", "extended_unified",
                             "field_of_view", "division", "thin_prism_fisheye", "fisheye624", "equirectangular"]),
    "colmap-bin": (".bin", ["pinhole", "opencv4", "opencv8", "kannala_brandt", "extended_unified",
                            "field_of_view", "division", "thin_prism_fisheye", "fisheye624", "equirectangular"]),
    "opencv-file": (".yaml", ["pinhole", "opencv4", "opencv5", "opencv8", "opencv14", "kannala_brandt", "mei"]),
    "kalibr": (".yaml", ["pinhole", "opencv4", "kannala_brandt", "field_of_view", "mei", "mei_nodist",
                         "extended_unified", "double_sphere"]),
    "basalt": (".json", ["pinhole", "opencv8", "kannala_brandt", "double_sphere", "extended_unified", "unified",
                         "field_of_view"]),
    "nerfstudio": (".json", ["pinhole", "opencv5", "kannala_brandt", "equirectangular"]),
    "dac": (".json", ["pinhole", "kannala_brandt", "mei", "equirectangular"]),
}
CASES = [(f, c) for f, (_, cams) in SUPPORTED.items() for c in cams]


def same(a, b, rel=1e-12):
    """Same model and size, parameters equal up to the rounding of a +-0.5 px shift."""
    assert type(a) is type(b) and a.size == b.size
    for k, v in a.params.items():
        assert b.params[k] == pytest.approx(v, rel=rel, abs=1e-12), k


@pytest.mark.parametrize("fmt,name", CASES, ids=[f"{f}-{c}" for f, c in CASES])
def test_round_trip_every_format_and_model(tmp_path, fmt, name):
    cam = CAMS[name]()
    path = tmp_path / f"cam{SUPPORTED[fmt][0]}"
    save_camera(cam, path, format=fmt)
    assert detect_format(path) == fmt  # the content alone identifies the format
    same(cam, load_camera(path))
    same(cam, load_camera(path, format=fmt))


@pytest.mark.parametrize("fmt", ["colmap-text", "colmap-bin", "kalibr", "basalt", "nerfstudio", "camgeo-json"])
def test_multi_camera_round_trip(tmp_path, fmt):
    cams = {"cam0": CAMS["kannala_brandt"](), "cam1": CAMS["pinhole"]()} if fmt != "basalt" else \
        {0: CAMS["double_sphere"](), 1: CAMS["kannala_brandt"]()}
    if fmt.startswith("colmap"):
        cams = {3: CAMS["kannala_brandt"](), 7: CAMS["opencv4"]()}
    path = tmp_path / f"cams{SUPPORTED[fmt][0]}"
    save_cameras(cams, path, format=fmt)
    back = load_cameras(path)
    assert len(back) == 2
    for (k, c), (k2, c2) in zip(cams.items(), back.items()):
        same(c, c2)
        if fmt != "nerfstudio":
            assert str(k) == str(k2)
    with pytest.raises(CameraFileError, match="different cameras"):
        load_camera(path)
    same(cams[next(iter(cams))], load_camera(path, camera=str(next(iter(cams)))))


def test_extension_picks_the_format(tmp_path):
    cam = CAMS["kannala_brandt"]()
    for ext, fmt in [(".json", "camgeo-json"), (".yml", "camgeo-yaml"), (".txt", "colmap-text"),
                     (".bin", "colmap-bin"), (".xml", "opencv-file")]:
        save_camera(cam, tmp_path / f"c{ext}")
        assert detect_format(tmp_path / f"c{ext}") == fmt
    with pytest.raises(ValueError, match="extension"):
        save_camera(cam, tmp_path / "c.cam")


def test_camgeo_json_is_schema_valid_and_tagged(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    from camgeo.io._native import schema

    jsonschema.Draft202012Validator.check_schema(schema())
    save_camera(CAMS["double_sphere"](), tmp_path / "c.json")
    doc = json.loads((tmp_path / "c.json").read_text())
    assert doc["format"] == "camgeo-camera/1"
    jsonschema.validate(doc, schema())
    from camgeo.cli import _EXAMPLES_DIR

    for p in _EXAMPLES_DIR.glob("*.json"):
        jsonschema.validate(json.loads(p.read_text()), schema())


# ------------------------------------------------------------ foreign files
def _fs_write(path, entries):
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for k, v in entries:
        fs.write(k, v)
    fs.release()


K = np.array([[500.0, 0.0, 320.5], [0.0, 505.0, 240.25], [0.0, 0.0, 1.0]])


@pytest.mark.parametrize("ext", [".yaml", ".xml", ".json"])
def test_opencv_calibrate_camera_file(tmp_path, ext):
    # what OpenCV's calibration sample writes after calibrateCamera (5 coefficients, no model key)
    D = np.array([[-0.21], [0.05], [1e-3], [-2e-3], [0.01]])
    p = tmp_path / f"calib{ext}"
    _fs_write(p, [("image_width", 640), ("image_height", 480), ("flags", 0), ("camera_matrix", K),
                  ("distortion_coefficients", D), ("avg_reprojection_error", 0.3)])
    cam = load_camera(p)
    assert cam == camgeo.OpenCV(width=640, height=480, fx=500, fy=505, cx=320.5, cy=240.25, k1=-0.21, k2=0.05,
                                p1=1e-3, p2=-2e-3, k3=0.01)


def test_opencv_fisheye_tutorial_file(tmp_path):
    D = np.array([[0.1], [-0.02], [0.003], [-0.0004]])
    p = tmp_path / "fisheye.yaml"
    _fs_write(p, [("image_width", 640), ("image_height", 480), ("fisheye_model", 1), ("camera_matrix", K),
                  ("distortion_coefficients", D)])
    cam = load_camera(p)
    assert cam == camgeo.KannalaBrandt(width=640, height=480, fx=500, fy=505, cx=320.5, cy=240.25, k1=0.1,
                                       k2=-0.02, k3=0.003, k4=-0.0004)
    # the same four numbers without the flag are ambiguous: refused unless the model is named
    q = tmp_path / "ambiguous.yaml"
    _fs_write(q, [("image_width", 640), ("image_height", 480), ("camera_matrix", K), ("distortion_coefficients", D)])
    with pytest.raises(CameraFileError, match="ambiguous.*model="):
        load_camera(q)
    assert load_camera(q, model="kannala_brandt") == cam
    assert load_camera(q, model="opencv").model == "opencv"


def test_opencv_omnidir_file(tmp_path):
    # OpenCV's omni_calibration sample: camera_matrix, distortion_coefficients 1x4, xi as 1x1 Mat, no size
    p = tmp_path / "omni.xml"
    _fs_write(p, [("flags", 0), ("camera_matrix", K), ("distortion_coefficients", np.array([[-0.1, 0.02, 1e-3, -1e-3]])),
                  ("xi", np.array([[1.25]])), ("rms", 0.2)])
    with pytest.raises(CameraFileError, match="image_width.*image_size"):
        load_camera(p)
    cam = load_camera(p, image_size=(640, 480))
    assert cam == camgeo.Mei(width=640, height=480, fx=500, fy=505, cx=320.5, cy=240.25, xi=1.25, k1=-0.1,
                             k2=0.02, p1=1e-3, p2=-1e-3)
    # and what camgeo writes projects exactly like cv2.omnidir does
    save_camera(cam, tmp_path / "mine.yaml", format="opencv-file")
    fs = cv2.FileStorage(str(tmp_path / "mine.yaml"), cv2.FILE_STORAGE_READ)
    Km, Dm, xi = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat(), fs.getNode("xi").real()
    fs.release()
    pts = np.array([[[0.1, -0.2, 1.0], [0.5, 0.3, 0.4], [-0.3, 0.1, 0.8]]])
    uv_cv, _ = cv2.omnidir.projectPoints(pts, np.zeros(3), np.zeros(3), Km, xi, Dm.ravel())
    uv, ok = cam.project(pts[0])
    assert ok.all()
    np.testing.assert_allclose(uv, uv_cv[0], atol=1e-9)


def test_opencv_skew_is_refused(tmp_path):
    p = tmp_path / "skew.yaml"
    Ks = K.copy()
    Ks[0, 1] = 0.7
    _fs_write(p, [("image_width", 640), ("image_height", 480), ("camera_matrix", Ks),
                  ("distortion_coefficients", np.zeros((5, 1)))])
    with pytest.raises(CameraFileError, match="skew"):
        load_camera(p)


KALIBR = """\
cam0:
  cam_overlaps: [1]
  camera_model: ds
  distortion_coeffs: []
  distortion_model: none
  intrinsics: [-0.2409573942178872, 0.566996899163044, 349.7560023050409, 348.72454229977037, 365.89440762590149,
    249.32995565708704]
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  T_cn_cnm1:
  - [0.99, 0.0, 0.0, 0.1]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
  camera_model: omni
  distortion_coeffs: [-0.1, 0.02, 0.001, -0.002]
  distortion_model: radtan
  intrinsics: [1.3, 760.1, 759.3, 370.2, 251.4]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
"""


def test_kalibr_camchain(tmp_path):
    p = tmp_path / "camchain.yaml"
    p.write_text(KALIBR)
    assert detect_format(p) == "kalibr"
    cams = load_cameras(p)
    assert cams["cam0"] == camgeo.DoubleSphere(width=752, height=480, fx=349.7560023050409, fy=348.72454229977037,
                                               cx=365.89440762590149, cy=249.32995565708704,
                                               xi=-0.2409573942178872, alpha=0.566996899163044)
    assert cams["cam1"] == camgeo.Mei(width=752, height=480, fx=760.1, fy=759.3, cx=370.2, cy=251.4, xi=1.3,
                                      k1=-0.1, k2=0.02, p1=0.001, p2=-0.002)
    bad = tmp_path / "bad.yaml"
    bad.write_text(KALIBR.replace("intrinsics: [1.3, 760.1", "intrinsics: [760.1"))
    with pytest.raises(CameraFileError, match=r"cam1/intrinsics.*expected 5 numbers"):
        load_cameras(bad)


BASALT = {
    "value0": {
        "T_imu_cam": [{"px": -0.0168, "py": -0.0689, "pz": 0.0051, "qx": -0.0072, "qy": 0.0075, "qz": 0.7018,
                       "qw": 0.7123}],
        "intrinsics": [{"camera_type": "eucm", "intrinsics": {"fx": 460.76484651566468, "fy": 459.4051018049483,
                                                              "cx": 365.8937161309615, "cy": 249.33499869752445,
                                                              "alpha": 0.5903365915227143,
                                                              "beta": 1.127468196965374}}],
        "resolution": [[752, 480]],
        "vignette": [],
        "calib_accel_bias": [0.0] * 9,
        "imu_update_rate": 200.0,
        "cam_time_offset_ns": 0,
    }
}


def test_basalt_calibration(tmp_path):
    p = tmp_path / "calibration.json"
    p.write_text(json.dumps(BASALT, indent=4))
    assert detect_format(p) == "basalt"
    cam = load_camera(p)
    assert cam == camgeo.ExtendedUnified(width=752, height=480, fx=460.76484651566468, fy=459.4051018049483,
                                         cx=365.8937161309615, cy=249.33499869752445, alpha=0.5903365915227143,
                                         beta=1.127468196965374)
    bad = json.loads(json.dumps(BASALT))
    bad["value0"]["intrinsics"][0]["camera_type"] = "bal"
    p.write_text(json.dumps(bad))
    with pytest.raises(CameraFileError, match=r"intrinsics\[0\]/camera_type.*'bal'"):
        load_camera(p)


def test_nerfstudio_transforms_shift_and_frames(tmp_path):
    doc = {"camera_model": "OPENCV_FISHEYE", "fl_x": 789.9, "fl_y": 791.5, "cx": 879.2, "cy": 584.8, "w": 1752,
           "h": 1168, "k1": -0.0295, "k2": -0.0058, "k3": -0.0021, "k4": 0.00015,
           "frames": [{"file_path": "images/a.jpg", "transform_matrix": np.eye(4).tolist()}]}
    p = tmp_path / "transforms.json"
    p.write_text(json.dumps(doc))
    cam = load_camera(p)
    # nerfstudio samples pixel i at i + 0.5 (COLMAP-style centres): camgeo cx = cx - 0.5
    same(cam, camgeo.KannalaBrandt(width=1752, height=1168, fx=789.9, fy=791.5, cx=878.7, cy=584.3, k1=-0.0295,
                                   k2=-0.0058, k3=-0.0021, k4=0.00015))
    # per-frame intrinsics override the top level: one camera per frame
    doc["frames"] = [{"file_path": "a.jpg", "fl_x": 700.0}, {"file_path": "b.jpg"}]
    p.write_text(json.dumps(doc))
    cams = load_cameras(p)
    assert set(cams) == {"a.jpg", "b.jpg"} and cams["a.jpg"].fx == 700.0 and cams["b.jpg"].fx == 789.9
    # perspective k4 is nerfstudio's r^8 term, not OpenCV's rational k4
    p.write_text(json.dumps({"camera_model": "OPENCV", "fl_x": 500, "fl_y": 500, "cx": 320, "cy": 240, "w": 640,
                             "h": 480, "k1": 0.1, "k4": 0.01}))
    with pytest.raises(CameraFileError, match="k4"):
        load_camera(p)


def test_nerfstudio_equirectangular_convention(tmp_path):
    # nerfstudio: fl_x = fl_y = h = w / 2, cx = w / 2, cy = h / 2 for a full panorama
    p = tmp_path / "transforms.json"
    p.write_text(json.dumps({"camera_model": "EQUIRECTANGULAR", "fl_x": 240, "fl_y": 240, "cx": 240, "cy": 120,
                             "w": 480, "h": 240, "frames": []}))
    same(load_camera(p), camgeo.Equirectangular.full(240))


SCANNETPP_SAMPLE = {
    "dataset_name": "scannetpp", "image_filename": "demo/input/scannetpp_rgb.jpg",
    "annotation_filename_depth": None, "depth_scale": 1000.0, "fishey_grid": None, "crop_wFoV": 180,
    "fwd_sz": [500, 750], "erp": False,
    "cam_params": {"dataset": "scannetpp", "fl_x": 789.9080967683176, "fl_y": 791.5566599926353,
                   "cx": 879.203786509326, "cy": 584.7893145555763, "k1": -0.029473047856246333,
                   "k2": -0.005769803970428537, "k3": -0.002148236771485755, "k4": 0.00014840568362061509,
                   "camera_model": "OPENCV_FISHEYE"},
}


def test_dac_sample_image_size_from_the_image(tmp_path):
    # the layout of the official repository: demo/input/<sample>.json with repo-relative image paths
    (tmp_path / "demo" / "input").mkdir(parents=True)
    p = tmp_path / "demo" / "input" / "scannetpp_sample.json"
    p.write_text(json.dumps(SCANNETPP_SAMPLE, indent=4))
    with pytest.raises(CameraFileError, match="image_size"):
        load_camera(p)  # no image yet: nothing is guessed
    cv2.imwrite(str(tmp_path / "demo" / "input" / "scannetpp_rgb.jpg"), np.zeros((1168, 1752, 3), np.uint8))
    assert detect_format(p) == "dac"
    cam = load_camera(p)
    cp = SCANNETPP_SAMPLE["cam_params"]
    same(cam, camgeo.KannalaBrandt(width=1752, height=1168, fx=cp["fl_x"], fy=cp["fl_y"], cx=cp["cx"] - 0.5,
                                   cy=cp["cy"] - 0.5, k1=cp["k1"], k2=cp["k2"], k3=cp["k3"], k4=cp["k4"]))
    assert load_camera(p, image_size=(876, 584)).size == (876, 584)


def test_dac_erp_and_mei_samples(tmp_path):
    p = tmp_path / "m3d.json"
    p.write_text(json.dumps({"dataset_name": "matterport3d", "image_filename": "x.png", "erp": True,
                             "cam_params": {"dataset": "matterport3d", "camera_model": "ERP"}}))
    assert load_camera(p, image_size=(1024, 512)) == camgeo.Equirectangular.full(512)
    with pytest.raises(CameraFileError, match="width = 2"):
        load_camera(p, image_size=(1000, 512))
    p.write_text(json.dumps({"cam_params": {"dataset": "kitti360", "fx": 1336.3, "fy": 1335.8, "cx": 716.9,
                                            "cy": 705.8, "xi": 2.2134, "k1": 0.0168, "k2": 1.6549,
                                            "p1": 4.2e-4, "p2": 4.2e-4, "camera_model": "MEI"}}))
    same(load_camera(p, image_size=(1400, 1400)),
         camgeo.Mei(width=1400, height=1400, fx=1336.3, fy=1335.8, cx=716.4, cy=705.3, xi=2.2134, k1=0.0168,
                    k2=1.6549, p1=4.2e-4, p2=4.2e-4))


def test_colmap_bin_matches_pycolmap(tmp_path):
    pycolmap = pytest.importorskip("pycolmap")
    rec = pycolmap.Reconstruction()
    rec.add_camera(pycolmap.Camera(model="OPENCV_FISHEYE", width=640, height=480,
                                   params=[300.0, 301.0, 320.5, 240.5, 0.01, -0.002, 3e-4, -1e-5], camera_id=4))
    rec.add_camera(pycolmap.Camera(model="PINHOLE", width=320, height=200, params=[200.0, 201.0, 160.0, 100.0],
                                   camera_id=9))
    rec.write_binary(str(tmp_path))
    rec.write_text(str(tmp_path))
    for name in ("cameras.bin", "cameras.txt"):
        cams = load_cameras(tmp_path / name)
        assert set(cams) == {4, 9}
        same(cams[4], camgeo.KannalaBrandt(width=640, height=480, fx=300, fy=301, cx=320, cy=240, k1=0.01,
                                           k2=-0.002, k3=3e-4, k4=-1e-5))
        same(cams[9], camgeo.Pinhole(width=320, height=200, fx=200, fy=201, cx=159.5, cy=99.5))
    # what camgeo writes, pycolmap reads back
    out = tmp_path / "mine"
    out.mkdir()
    save_cameras(load_cameras(tmp_path / "cameras.bin"), out / "cameras.bin")
    for name in ("images.bin", "points3D.bin", "frames.bin", "rigs.bin"):
        if (tmp_path / name).exists():
            (out / name).write_bytes((tmp_path / name).read_bytes())
    back = pycolmap.Reconstruction(str(out))
    assert sorted(back.cameras) == [4, 9]
    np.testing.assert_allclose(back.cameras[4].params, [300.0, 301.0, 320.5, 240.5, 0.01, -0.002, 3e-4, -1e-5])


# ------------------------------------------------------------------ errors
def test_errors_name_file_place_and_expectation(tmp_path):
    p = tmp_path / "broken.json"
    p.write_text('{"format": "camgeo-camera/1",\n "model": "pinhole", "width": 10,\n "height": }')
    with pytest.raises(CameraFileError, match=r"broken\.json \(line 3, column"):
        load_camera(p, format="camgeo-json")
    p.write_text(json.dumps({"format": "camgeo-camera/1", "model": "pinhole", "width": 10, "height": 10,
                             "params": {"fx": 5, "fy": "five", "cx": 4.5, "cy": 4.5}}))
    with pytest.raises(CameraFileError, match=r"broken\.json.*params/fy"):
        load_camera(p)
    p.write_text(json.dumps({"format": "camgeo-camera/1", "model": "pinhole", "width": 10, "height": 10,
                             "params": {"fx": 5, "fy": 10**400, "cx": 4.5, "cy": 4.5}}))
    with pytest.raises(CameraFileError, match=r"broken\.json.*params/fy.*finite number"):
        load_camera(p)  # an integer beyond the float range (found by tests/test_io_fuzz.py)
    p.write_text(json.dumps({"format": "camgeo-camera/1", "model": "pinhole", "width": 10, "height": 10,
                             "params": {"fx": 5, "fy": 5, "cx": 4.5}}))
    with pytest.raises(CameraFileError, match=r"missing required parameter 'cy'"):
        load_camera(p)
    p.write_text(json.dumps({"format": "camgeo-camera/1", "model": "pinhol", "width": 10, "height": 10,
                             "params": {"fx": 5, "fy": 5, "cx": 4.5, "cy": 4.5}}))
    with pytest.raises(CameraFileError, match=r"Did you mean 'pinhole'"):
        load_camera(p)
    p.write_text(json.dumps({"format": "camgeo-camera/2", "model": "pinhole"}))
    with pytest.raises(CameraFileError, match=r"camgeo-camera/1"):
        load_camera(p, format="camgeo-json")
    p.write_text('{"something": "else"}')
    with pytest.raises(CameraFileError, match=r"not a camera format camgeo reads \(looks like a JSON document with top-level keys something\); supported: .*kalibr"):
        load_camera(p)
    with pytest.raises(CameraFileError, match="no such file"):
        load_camera(tmp_path / "missing.json")


def test_colmap_errors(tmp_path):
    p = tmp_path / "cameras.txt"
    assert_file_error(load_cameras, p, "# comment\n1 PINHOLE 640 480 500 500 320 240\n2 OPENCV 640 480 500 500 320\n",
                      r"line 3.*OPENCV has 8 parameters, got 3")
    assert_file_error(load_cameras, p, "1 NOT_A_MODEL 640 480 1 2 3\n", r"line 1.*unknown COLMAP model",
                      format="colmap-text")
    b = tmp_path / "cameras.bin"
    b.write_bytes(struct.pack("<Q", 2) + struct.pack("<iiQQ", 1, 1, 640, 480) + struct.pack("<4d", 1, 1, 1, 1))
    with pytest.raises(CameraFileError, match=r"camera record 1.*ends inside a camera header"):
        load_cameras(b, format="colmap-bin")


def test_writers_refuse_what_a_format_cannot_hold(tmp_path):
    with pytest.raises(CameraFileError, match="cannot store|Mei|stores"):
        save_camera(CAMS["double_sphere"](), tmp_path / "c.txt")
    with pytest.raises(CameraFileError, match="double_sphere"):
        save_camera(CAMS["double_sphere"](), tmp_path / "c.xml")
    with pytest.raises(CameraFileError, match="k4"):
        save_camera(CAMS["opencv8"](), tmp_path / "c.yaml", format="kalibr")
    with pytest.raises(CameraFileError, match="one camera"):
        save_cameras({"a": CAMS["pinhole"](), "b": CAMS["pinhole"]()}, tmp_path / "c.xml")
    with pytest.raises(ValueError, match="unknown camera file format"):
        save_camera(CAMS["pinhole"](), tmp_path / "c.json", format="nope")


def test_inputs_not_mutated_and_half_pixel_exact(tmp_path):
    cam = camgeo.Pinhole(width=4, height=2, fx=1.0, fy=1.0, cx=1.5, cy=0.5)
    save_camera(cam, tmp_path / "c.txt")
    line = [ln for ln in (tmp_path / "c.txt").read_text().splitlines() if not ln.startswith("#")][0]
    # COLMAP's principal point is camgeo's + 0.5
    assert line.split()[:4] == ["1", "SIMPLE_PINHOLE", "4", "2"] and [float(t) for t in line.split()[4:]] == [
        1.0, 2.0, 1.0]
    assert cam.cx == 1.5 and math.isfinite(cam.fx)


def test_every_colmap_model_from_pycolmap_files(tmp_path):
    """Every COLMAP model, in files pycolmap writes, loads into a camgeo camera that projects
    like pycolmap (COLMAP pixels = camgeo pixels + 0.5)."""
    pycolmap = pytest.importorskip("pycolmap")
    rec = pycolmap.Reconstruction()
    names = {}
    for m in pycolmap.CameraModelId.__members__.values():
        if m.value < 0:
            continue
        cam = pycolmap.Camera.create_from_model_id(m.value + 1, m, 500.0, 640, 320)
        p = np.array(cam.params)
        if m.name != "FOV":  # FOV's omega default is its only extra parameter and must stay > 0
            for i in cam.extra_params_idxs():
                p[i] = 0.01 * (1 + i % 3)
        cam.params = p
        rec.add_camera(cam)
        names[m.value + 1] = m.name
    rec.write_binary(str(tmp_path))
    rec.write_text(str(tmp_path))
    pts = np.array([[0.1, -0.05, 1.0], [-0.3, 0.2, 1.0], [0.02, 0.01, 1.0]])
    for fname in ("cameras.bin", "cameras.txt"):
        cams = load_cameras(tmp_path / fname)
        assert set(cams) == set(names)
        for cid, name in names.items():
            uv, ok = cams[cid].project(pts)
            assert ok.all(), name
            np.testing.assert_allclose(uv + 0.5, rec.cameras[cid].img_from_cam(pts), atol=1e-9, err_msg=name)


_f = st.floats(min_value=50.0, max_value=2000.0, allow_nan=False)
_c = st.floats(min_value=-10.0, max_value=1000.0, allow_nan=False)
_k = st.floats(min_value=-1e-3, max_value=1e-3, allow_nan=False)


@settings(max_examples=25, deadline=None)
@given(fx=_f, fy=_f, cx=_c, cy=_c, k1=_k, k2=_k, k3=_k, k4=_k,
       fmt=st.sampled_from(["camgeo-json", "camgeo-yaml", "kalibr", "basalt", "opencv-file", "colmap-text",
                            "colmap-bin", "nerfstudio", "dac"]))
def test_numbers_survive_every_text_and_binary_format(tmp_path_factory, fx, fy, cx, cy, k1, k2, k3, k4, fmt):
    cam = camgeo.KannalaBrandt(width=1000, height=900, fx=fx, fy=fy, cx=cx, cy=cy, k1=k1, k2=k2, k3=k3, k4=k4)
    path = tmp_path_factory.mktemp("h") / f"c{SUPPORTED[fmt][0]}"
    save_camera(cam, path, format=fmt)
    back = load_camera(path)
    if fmt.startswith("camgeo") or fmt in ("kalibr", "basalt", "opencv-file"):
        assert back == cam  # no shift: bit-exact
    else:
        same(cam, back, rel=1e-13)  # +-0.5 px shift: exact up to one rounding of cx, cy
