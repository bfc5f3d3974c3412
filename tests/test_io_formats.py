"""Calibration files of Kalibr/OpenVINS, ROS, ORB-SLAM3, camodocal/VINS-Fusion and the
OpenCV tutorial, written by hand in each tool's published layout: detection, the
numbers checked against OpenCV's own projection functions, round trips, and errors."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import assert_file_error

import camgeo
from camgeo.io import CameraFileError, detect_format, load_camera, load_cameras, save_camera, save_cameras

cv2 = pytest.importorskip("cv2")

PTS = np.array([[0.1, -0.2, 1.0], [0.5, 0.3, 0.4], [-0.3, 0.1, 0.8], [0.02, 0.01, 1.0], [-0.6, -0.4, 0.9]])


def cv_pinhole(K, D, pts=PTS):
    return cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, np.asarray(D, float))[0].reshape(-1, 2)


def cv_fisheye(K, D, pts=PTS):
    return cv2.fisheye.projectPoints(pts.reshape(1, -1, 3), np.zeros(3), np.zeros(3), K,
                                     np.asarray(D, float))[0].reshape(-1, 2)


def assert_projects_like(cam, uv_ref, pts=PTS):
    uv, ok = cam.project(pts)
    assert ok.all()
    np.testing.assert_allclose(uv, uv_ref, atol=1e-8)


def K_of(fx, fy, cx, cy):
    return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])


# ------------------------------------------------------------ Kalibr / OpenVINS
# OpenVINS' kalibr_imucam_chain.yaml: %YAML:1.0 first line, T_imu_cam (camera -> IMU),
# block sequences indented under their key, comments after keys.
OPENVINS_EUROC = """%YAML:1.0

cam0:
  T_imu_cam: #rotation from camera to IMU R_CtoI, position of camera in IMU p_CinI
    - [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975]
    - [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768]
    - [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949]
    - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv
  resolution: [752, 480]
  rostopic: /cam0/image_raw
cam1:
  T_imu_cam: #rotation from camera to IMU R_CtoI, position of camera in IMU p_CinI
    - [0.0125552670891, -0.999755099723, 0.0182237714554, -0.0198435579556]
    - [0.999598781151, 0.0130119051815, 0.0251588363115, 0.0453689425024]
    - [-0.0253898008918, 0.0179005838253, 0.999517347078, 0.00786212447038]
    - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [-0.28368365,0.07451284,-0.00010473,-3.55590700e-05]
  distortion_model: radtan
  intrinsics: [457.587, 456.134, 379.999, 255.238] #fu, fv, cu, cv
  resolution: [752, 480]
  rostopic: /cam1/image_raw
"""

# Kalibr's own output (no header): T_cam_imu (IMU -> camera), T_cn_cnm1 (cam0 -> cam1),
# sequences at their key's indentation, equidistant fisheye (a T265-like stereo pair).
def _rot(ax, ay, az):
    return camgeo.rotation_z(az) @ camgeo.rotation_y(ay) @ camgeo.rotation_x(ax)


T_CAM0_IMU = np.eye(4)
T_CAM0_IMU[:3, :3] = _rot(0.01, -0.02, math.pi)
T_CAM0_IMU[:3, 3] = [0.0098, 0.0040, -0.0152]
T_CAM1_CAM0 = np.eye(4)
T_CAM1_CAM0[:3, :3] = _rot(0.0011, -0.0046, -0.0021)
T_CAM1_CAM0[:3, 3] = [-0.0627, -2.8e-05, -0.00033]


def _rows(T, ind):
    return "".join(f"{ind}- [{', '.join(repr(float(v)) for v in row)}]\n" for row in T)


KALIBR_T265 = (
    "cam0:\n  T_cam_imu:\n" + _rows(T_CAM0_IMU, "  ")
    + "  cam_overlaps: [1]\n  camera_model: pinhole\n"
    "  distortion_coeffs: [-0.003269003229949738, 0.05405258144204682, -0.05159409563898941, 0.010749180190267004]\n"
    "  distortion_model: equidistant\n"
    "  intrinsics: [282.019963259348, 280.7145153126385, 415.9558137753508, 396.6613771975339]\n"
    "  resolution: [848, 800]\n  rostopic: /t265/fisheye1/image_raw\n  timeshift_cam_imu: 0.0056\n"
    "cam1:\n  T_cam_imu:\n" + _rows(T_CAM1_CAM0 @ T_CAM0_IMU, "  ")
    + "  T_cn_cnm1:\n" + _rows(T_CAM1_CAM0, "  ")
    + "  cam_overlaps: [0]\n  camera_model: pinhole\n"
    "  distortion_coeffs: [-0.0028480208540388407, 0.05429895807264252, -0.0516469474707301, 0.010954064142332987]\n"
    "  distortion_model: equidistant\n"
    "  intrinsics: [281.49219856329046, 280.3289056204996, 414.09933409091184, 406.02198481912353]\n"
    "  resolution: [848, 800]\n  rostopic: /t265/fisheye2/image_raw\n"
)


def test_openvins_kalibr_with_opencv_header(tmp_path):
    p = tmp_path / "kalibr_imucam_chain.yaml"
    p.write_text(OPENVINS_EUROC)
    assert detect_format(p) == "kalibr"
    cams = load_cameras(p)
    assert list(cams) == ["cam0", "cam1"]
    assert_projects_like(cams["cam0"], cv_pinhole(K_of(458.654, 457.296, 367.215, 248.375),
                                                  [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]))
    rig = camgeo.load_rig(p)
    assert rig.frames == ["cam0", "cam1", "imu"]
    T_imu_cam0 = np.array([[0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975],
                           [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768],
                           [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949], [0, 0, 0, 1]])
    np.testing.assert_array_equal(rig.transform("imu", "cam0"), T_imu_cam0)
    # the EuRoC stereo baseline: cam1 sits ~0.11 m from cam0
    assert rig.transform("cam0", "cam1")[:3, 3] == pytest.approx([0.110, -0.0004, 0.0009], abs=2e-3)


def test_kalibr_camchain_imucam_rig(tmp_path):
    p = tmp_path / "camchain-imucam.yaml"
    p.write_text(KALIBR_T265)
    assert detect_format(p) == "kalibr"
    rig = camgeo.load_rig(p)
    assert_projects_like(rig["cam1"], cv_fisheye(
        K_of(281.49219856329046, 280.3289056204996, 414.09933409091184, 406.02198481912353),
        [-0.0028480208540388407, 0.05429895807264252, -0.0516469474707301, 0.010954064142332987]))
    np.testing.assert_allclose(rig.transform("cam1", "cam0"), T_CAM1_CAM0, atol=1e-15)
    np.testing.assert_allclose(rig.transform("cam0", "imu"), T_CAM0_IMU, atol=1e-15)
    # a point in the IMU frame, seen by cam1, through both chains
    X = np.array([[0.3, -0.1, 2.0]])
    np.testing.assert_allclose(rig.transform_points(X, "cam1", "imu"),
                               (T_CAM1_CAM0 @ T_CAM0_IMU @ np.r_[X[0], 1])[None, :3], atol=1e-14)
    # save_rig -> Kalibr -> load_rig is exact
    q = tmp_path / "out.yaml"
    camgeo.save_rig(rig, q, format="kalibr")
    back = camgeo.load_rig(q)
    assert back.cameras == rig.cameras
    np.testing.assert_allclose(back.transform("cam1", "cam0"), T_CAM1_CAM0, atol=1e-15)
    np.testing.assert_allclose(back.transform("cam1", "imu"), T_CAM1_CAM0 @ T_CAM0_IMU, atol=1e-15)


# --------------------------------------------------------------------- ROS
ROS_PLUMB_BOB = """image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [415.12614, 0., 320.52373,
         0., 410.49986, 240.14929,
         0., 0., 1.]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.017697, -0.007270, 0.005751, -0.000139, 0.0012]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1., 0., 0., 0., 1., 0., 0., 0., 1.]
projection_matrix:
  rows: 3
  cols: 4
  data: [415.12614, 0., 320.52373, 0., 0., 410.27547, 240.89776, 0., 0., 0., 1., 0.]
"""


def test_ros_camera_info_models(tmp_path):
    p = tmp_path / "ost.yaml"
    p.write_text(ROS_PLUMB_BOB)
    assert detect_format(p) == "ros"
    K = K_of(415.12614, 410.49986, 320.52373, 240.14929)
    assert_projects_like(load_camera(p), cv_pinhole(K, [-0.017697, -0.007270, 0.005751, -0.000139, 0.0012]))
    D8 = [0.2, -0.05, 1e-3, -2e-3, 0.01, 0.15, -0.02, 0.004]
    p.write_text(ROS_PLUMB_BOB.replace("plumb_bob", "rational_polynomial").replace(
        "cols: 5\n  data: [-0.017697, -0.007270, 0.005751, -0.000139, 0.0012]",
        f"cols: 8\n  data: {D8}"))
    assert_projects_like(load_camera(p), cv_pinhole(K, D8))
    D4 = [0.1, -0.02, 0.003, -0.0004]
    p.write_text(ROS_PLUMB_BOB.replace("plumb_bob", "equidistant").replace(
        "cols: 5\n  data: [-0.017697, -0.007270, 0.005751, -0.000139, 0.0012]", f"cols: 4\n  data: {D4}"))
    cam = load_camera(p)
    assert cam.model == "kannala_brandt"
    assert_projects_like(cam, cv_fisheye(K, D4))
    # an old file without distortion_model is plumb_bob, as camera_calibration_parsers reads it
    p.write_text(ROS_PLUMB_BOB.replace("distortion_model: plumb_bob\n", ""))
    assert load_camera(p).model == "opencv"
    p.write_text(ROS_PLUMB_BOB.replace("plumb_bob", "fisheye"))
    with pytest.raises(CameraFileError, match=r"distortion_model.*plumb_bob, rational_polynomial, equidistant"):
        load_camera(p)


@pytest.mark.parametrize("cam", [
    camgeo.OpenCV(width=640, height=480, fx=500.5, fy=501.25, cx=319.5, cy=239.25, k1=-0.2, k2=0.05, p1=1e-3,
                  p2=-2e-3, k3=0.01),
    camgeo.OpenCV(width=640, height=480, fx=500.5, fy=501.25, cx=319.5, cy=239.25, k1=0.2, k2=-0.05, k4=0.1),
    camgeo.KannalaBrandt(width=848, height=800, fx=282.0, fy=280.7, cx=415.9, cy=396.6, k1=-0.003, k2=0.054,
                         k3=-0.051, k4=0.0107),
    camgeo.Pinhole(width=64, height=48, fx=40.0, fy=41.0, cx=31.5, cy=23.5),
], ids=["plumb_bob", "rational_polynomial", "equidistant", "pinhole"])
def test_ros_writer_round_trip(tmp_path, cam):
    p = tmp_path / "ost.yaml"
    save_camera(cam, p, format="ros", camera_name="front")
    assert detect_format(p) == "ros" and load_camera(p) == cam
    import yaml

    doc = yaml.safe_load(p.read_text())
    assert list(doc) == ["image_width", "image_height", "camera_name", "camera_matrix", "distortion_model",
                         "distortion_coefficients", "rectification_matrix", "projection_matrix"]
    assert doc["camera_name"] == "front" and doc["projection_matrix"]["cols"] == 4


# ---------------------------------------------------------------- ORB-SLAM3
ORB_NEW_KB = """%YAML:1.0

#--------------------------------------------------------------------------------------------
# Camera Parameters. Adjust them!
#--------------------------------------------------------------------------------------------
File.version: "1.0"

Camera.type: "KannalaBrandt8"

# Left Camera calibration and distortion parameters (OpenCV)
Camera1.fx: 190.97847715128717
Camera1.fy: 190.9733070521226
Camera1.cx: 254.93170605935475
Camera1.cy: 256.8974428996504

# Kannala-Brandt distortion parameters
Camera1.k1: 0.0034823894022493434
Camera1.k2: 0.0007150348452162257
Camera1.k3: -0.0020532361418706202
Camera1.k4: 0.00020293673591811182

Camera2.fx: 190.44236969414825
Camera2.fy: 190.4344384721956
Camera2.cx: 252.59949716835982
Camera2.cy: 254.91723064636983
Camera2.k1: 0.0034003170790442797
Camera2.k2: 0.001766278153469831
Camera2.k3: -0.00266312569781606
Camera2.k4: 0.0003299517423931039

# Transformation matrix from right camera to left camera
Stereo.T_c1_c2: !!opencv-matrix
  rows: 4
  cols: 4
  dt: f
  data: [ {t12} ]

Camera1.overlappingBegin: 0
Camera1.overlappingEnd: 511
Camera.width: 512
Camera.height: 512
Camera.fps: 20
Camera.RGB: 1
Stereo.ThDepth: 40.0

# Transformation from body-frame (imu) to left camera
IMU.T_b_c1: !!opencv-matrix
   rows: 4
   cols: 4
   dt: f
   data: [{tb1}]
IMU.NoiseGyro: 0.00016 # 0.004 (VINS) # 0.00016 (TUM) # 0.00016    # rad/s^0.5 \t
ORBextractor.nFeatures: 1000 # Tested with 1250
Viewer.PointSize:2
"""

T_C1_C2 = np.eye(4)
T_C1_C2[:3, :3] = _rot(-0.0469, 0.0007, -0.0008)
T_C1_C2[:3, 3] = [0.101063427414194, 0.001946204678584, 0.001015350132563]
T_B_C1 = np.linalg.inv(T_CAM0_IMU)


def _flow(T, per_line=4):
    vals = [repr(float(v)) for v in np.asarray(T).ravel()]
    return ",\n          ".join(", ".join(vals[i:i + per_line]) for i in range(0, len(vals), per_line))


def test_orbslam3_v1_kannala_brandt_stereo_inertial(tmp_path):
    p = tmp_path / "TUM-VI.yaml"
    p.write_text(ORB_NEW_KB.replace("{t12}", _flow(T_C1_C2)).replace("{tb1}", _flow(T_B_C1)))
    assert detect_format(p) == "orbslam3"
    rig = camgeo.load_rig(p)
    assert rig.names == ["cam0", "cam1"] and rig["cam0"].size == (512, 512)
    assert_projects_like(rig["cam1"], cv_fisheye(
        K_of(190.44236969414825, 190.4344384721956, 252.59949716835982, 254.91723064636983),
        [0.0034003170790442797, 0.001766278153469831, -0.00266312569781606, 0.0003299517423931039]))
    np.testing.assert_allclose(rig.transform("cam0", "cam1"), T_C1_C2, atol=1e-15)
    np.testing.assert_allclose(rig.transform("imu", "cam0"), T_B_C1, atol=1e-15)
    # written back (v1.0 layout), read by camgeo and by OpenCV itself
    q = tmp_path / "out.yaml"
    camgeo.save_rig(rig, q, format="orbslam3")
    assert camgeo.load_rig(q) == camgeo.load_rig(q) and camgeo.load_rig(q).cameras == rig.cameras
    np.testing.assert_allclose(camgeo.load_rig(q).transform("cam1", "imu"), rig.transform("cam1", "imu"), atol=1e-15)
    fs = cv2.FileStorage(str(q), cv2.FILE_STORAGE_READ)  # our own well-formed file
    try:
        assert fs.getNode("Camera.type").string() == "KannalaBrandt8" and fs.getNode("Camera2.k4").real() == \
            rig["cam1"].k4
        np.testing.assert_array_equal(fs.getNode("Stereo.T_c1_c2").mat(), rig.transform("cam0", "cam1"))
        assert fs.getNode("ORBextractor.nFeatures").real() == 1000
    finally:
        fs.release()


ORB_OLD_PINHOLE = """%YAML:1.0

# Camera Parameters. Adjust them!
Camera.type: "PinHole"

# Camera calibration and distortion parameters (OpenCV)
Camera.fx: 458.654
Camera.fy: 457.296
Camera.cx: 367.215
Camera.cy: 248.375

Camera.k1: -0.28340811
Camera.k2: 0.07395907
Camera.p1: 0.00019359
Camera.p2: 1.76187114e-05

Camera.width: 752
Camera.height: 480

# Camera frames per second
Camera.fps: 20.0

# Transformation from camera to body-frame (imu)
Tbc: !!opencv-matrix
   rows: 4
   cols: 4
   dt: f
   data: [{tbc}]
IMU.AccWalk: 3.e-03 # 3.0000e-3
ORBextractor.nFeatures: 1000
Viewer.PointSize:2
"""


def test_orbslam3_old_layouts(tmp_path):
    p = tmp_path / "EuRoC.yaml"
    p.write_text(ORB_OLD_PINHOLE.replace("{tbc}", _flow(T_B_C1)))
    assert detect_format(p) == "orbslam3"
    cam = load_camera(p)
    assert_projects_like(cam, cv_pinhole(K_of(458.654, 457.296, 367.215, 248.375),
                                         [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]))
    np.testing.assert_allclose(camgeo.load_rig(p).transform("imu", "cam0"), T_B_C1, atol=1e-15)
    # old KannalaBrandt8 stereo: Camera. / Camera2. and Tlr as a 3x4 matrix
    old_kb = ORB_NEW_KB.replace('File.version: "1.0"\n', "").replace("Camera1.", "Camera.").replace(
        "Stereo.T_c1_c2: !!opencv-matrix\n  rows: 4", "Tlr: !!opencv-matrix\n  rows: 3").replace(
        "{t12}", _flow(T_C1_C2[:3])).replace("{tb1}", _flow(T_B_C1))
    p.write_text(old_kb)
    rig = camgeo.load_rig(p)
    np.testing.assert_allclose(rig.transform("cam0", "cam1"), T_C1_C2, atol=1e-15)
    assert rig["cam0"].model == "kannala_brandt" and rig["cam0"].k1 == 0.0034823894022493434
    # ORB-SLAM2 files without the image size need image_size=
    p.write_text(ORB_OLD_PINHOLE.replace("Camera.width: 752\nCamera.height: 480\n", "").replace("{tbc}",
                                                                                                 _flow(T_B_C1)))
    with pytest.raises(CameraFileError, match="image_size"):
        load_camera(p)
    assert load_camera(p, image_size=(752, 480)) == cam
    p.write_text(ORB_OLD_PINHOLE.replace('"PinHole"', '"Fisheye"').replace("{tbc}", _flow(T_B_C1)))
    with pytest.raises(CameraFileError, match=r"Camera.type.*PinHole, KannalaBrandt8, Rectified"):
        load_camera(p)


def test_orbslam3_writer_pinhole(tmp_path):
    cam = camgeo.OpenCV(width=752, height=480, fx=458.654, fy=457.296, cx=367.215, cy=248.375, k1=-0.28, k2=0.07,
                        p1=1.9e-4, p2=1.7e-5, k3=-0.01)
    p = tmp_path / "mono.yaml"
    save_camera(cam, p, format="orbslam3")
    assert detect_format(p) == "orbslam3" and load_camera(p) == cam
    with pytest.raises(CameraFileError, match="k4"):
        save_camera(cam.replace(k4=0.1), p, format="orbslam3")
    with pytest.raises(CameraFileError, match="one Camera.type"):
        save_cameras({"a": cam, "b": camgeo.KannalaBrandt(width=752, height=480, fx=1, fy=1, cx=1, cy=1)}, p,
                     format="orbslam3")


# --------------------------------------------------------- camodocal / VINS-Fusion
CAMODOCAL = {
    "PINHOLE": """%YAML:1.0
---
model_type: PINHOLE
camera_name: camera
image_width: 752
image_height: 480
distortion_parameters:
   k1: -2.9250563288482467e-01
   k2: 8.3305380138632271e-02
   p1: 2.4650824570721693e-05
   p2: -1.1770093773613896e-04
projection_parameters:
   fx: 4.6170381623421628e+02
   fy: 4.6043378588777085e+02
   cx: 3.6322379726457223e+02
   cy: 2.4818637846327383e+02
""",
    "MEI": """%YAML:1.0
---
model_type: MEI
camera_name: camera
image_width: 752
image_height: 480
mirror_parameters:
   xi: 3.6313355285286337e+00
distortion_parameters:
   k1: 1.1757726639872075e+00
   k2: 1.5491281051140213e+01
   p1: -8.1237172954550494e-04
   p2: 6.7297684030310243e-04
projection_parameters:
   gamma1: 2.1387619122017772e+03
   gamma2: 2.1315886210259278e+03
   u0: 3.6119856633263799e+02
   v0: 2.4827644773395667e+02
""",
    "KANNALA_BRANDT": """%YAML:1.0
---
model_type: KANNALA_BRANDT
camera_name: tumvi_cam0
image_width: 512
image_height: 512
projection_parameters:
   k2: 0.0034823894
   k3: 0.000715034845
   k4: -0.00205323614
   k5: 0.000202936736
   mu: 190.97847715128717
   mv: 190.9733070521226
   u0: 254.93170605935475
   v0: 256.8974428996504
""",
}


def test_camodocal_models_against_opencv(tmp_path):
    p = tmp_path / "cam0.yaml"
    p.write_text(CAMODOCAL["PINHOLE"])
    assert detect_format(p) == "camodocal"
    assert_projects_like(load_camera(p), cv_pinhole(
        K_of(4.6170381623421628e+02, 4.6043378588777085e+02, 3.6322379726457223e+02, 2.4818637846327383e+02),
        [-2.9250563288482467e-01, 8.3305380138632271e-02, 2.4650824570721693e-05, -1.1770093773613896e-04]))
    p.write_text(CAMODOCAL["MEI"])
    cam = load_camera(p)
    K = K_of(2.1387619122017772e+03, 2.1315886210259278e+03, 3.6119856633263799e+02, 2.4827644773395667e+02)
    small = PTS * [0.1, 0.1, 1.0]  # this lens (xi = 3.6) sees a narrow field
    uv_cv = cv2.omnidir.projectPoints(small.reshape(1, -1, 3), np.zeros(3), np.zeros(3), K, 3.6313355285286337,
                                      np.array([1.1757726639872075, 15.491281051140213, -8.1237172954550494e-04,
                                                6.7297684030310243e-04]))[0].reshape(-1, 2)
    assert_projects_like(cam, uv_cv, small)
    p.write_text(CAMODOCAL["KANNALA_BRANDT"])
    # camodocal's k2..k5 multiply theta^3..theta^9: cv2.fisheye's k1..k4
    assert_projects_like(load_camera(p), cv_fisheye(
        K_of(190.97847715128717, 190.9733070521226, 254.93170605935475, 256.8974428996504),
        [0.0034823894, 0.000715034845, -0.00205323614, 0.000202936736]))
    p.write_text(CAMODOCAL["MEI"].replace("MEI", "SCARAMUZZA"))
    with pytest.raises(CameraFileError, match="model_type.*OCamCalib"):
        load_camera(p)


VINS_MAIN = """%YAML:1.0

#common parameters
#support: 1 imu 1 cam; 1 imu 2 cam: 2 cam;
imu: 1
num_of_cam: 2

imu_topic: "/imu0"
image0_topic: "/cam0/image_raw"
output_path: "/home/user/output/"

cam0_calib: "cam0_mei.yaml"
cam1_calib: "cam1_kb.yaml"
image_width: 752
image_height: 480

# Extrinsic parameter between IMU and Camera.
estimate_extrinsic: 0   # 0  Have an accurate extrinsic parameters.

body_T_cam0: !!opencv-matrix
   rows: 4
   cols: 4
   dt: d
   data: [{b0}]

body_T_cam1: !!opencv-matrix
   rows: 4
   cols: 4
   dt: d
   data: [{b1}]

#feature traker paprameters
max_cnt: 150            # max feature number in feature tracking
"""


def test_vins_fusion_config_rig(tmp_path):
    (tmp_path / "cam0_mei.yaml").write_text(CAMODOCAL["MEI"])
    (tmp_path / "cam1_kb.yaml").write_text(CAMODOCAL["KANNALA_BRANDT"])
    b1 = T_B_C1 @ np.linalg.inv(T_CAM1_CAM0)
    p = tmp_path / "config" / "vins.yaml"
    p.parent.mkdir()
    p.write_text(VINS_MAIN.replace("{b0}", _flow(T_B_C1)).replace("{b1}", _flow(b1)).replace(
        '"cam0_mei.yaml"', '"../cam0_mei.yaml"').replace('"cam1_kb.yaml"', '"../cam1_kb.yaml"'))
    assert detect_format(p) == "vins-fusion"
    rig = camgeo.load_rig(p)
    assert rig.names == ["cam0", "cam1"] and rig["cam0"].model == "mei" and rig["cam1"].model == "kannala_brandt"
    np.testing.assert_allclose(rig.transform("cam1", "cam0"), T_CAM1_CAM0, atol=1e-14)
    assert set(load_cameras(p)) == {"cam0", "cam1"}
    p.write_text(VINS_MAIN.replace("{b0}", _flow(T_B_C1)).replace("{b1}", _flow(b1)))
    with pytest.raises(CameraFileError, match=r"cam0_calib.*does not exist"):
        camgeo.load_rig(p)


# ------------------------------------------------------------------- Basalt
def test_basalt_rig_quaternions(tmp_path):
    # T_imu_cam as Basalt writes it: px, py, pz, qx, qy, qz, qw (Hamilton, qw last)
    R = _rot(0.3, -0.2, 1.1)
    from camgeo.rotation import quaternion_from_matrix

    w, x, y, z = quaternion_from_matrix(R)
    # closed form check of the quaternion itself: rotation angle and axis
    ang = 2 * math.acos(w)
    assert np.allclose(np.cos(ang), (np.trace(R) - 1) / 2)
    doc = {"value0": {
        "T_imu_cam": [{"px": 0.1, "py": -0.2, "pz": 0.3, "qx": x, "qy": y, "qz": z, "qw": w},
                      {"px": 0.0, "py": 0.0, "pz": 0.0, "qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0}],
        "intrinsics": [{"camera_type": "ds", "intrinsics": {"fx": 349.7, "fy": 348.7, "cx": 365.9, "cy": 249.3,
                                                            "xi": -0.24, "alpha": 0.567}}] * 2,
        "resolution": [[752, 480], [752, 480]], "vignette": [], "cam_time_offset_ns": 0}}
    p = tmp_path / "calibration.json"
    p.write_text(json.dumps(doc, indent=4))
    rig = camgeo.load_rig(p)
    np.testing.assert_allclose(rig.rotation("imu", "cam0"), R, atol=1e-14)
    np.testing.assert_allclose(rig.transform("imu", "cam0")[:3, 3], [0.1, -0.2, 0.3])
    np.testing.assert_allclose(rig.rotation("cam1", "cam0"), R, atol=1e-14)
    q = tmp_path / "out.json"
    camgeo.save_rig(rig, q, format="basalt")
    np.testing.assert_allclose(camgeo.load_rig(q).transform("imu", "cam0"), rig.transform("imu", "cam0"), atol=1e-15)
    assert list(json.loads(q.read_text())["value0"]["T_imu_cam"][0]) == ["px", "py", "pz", "qx", "qy", "qz", "qw"]


# ------------------------------------------------------------- limits / errors
@pytest.mark.parametrize("bad", ["1e20", "18446744073709551615", ".nan", ".inf", "-3", "0", "12.5", "[]", "{}"])
def test_image_sizes_are_validated(tmp_path, bad):
    p = tmp_path / "cam.yaml"
    p.write_text(CAMODOCAL["PINHOLE"].replace("image_width: 752", f"image_width: {bad}"))
    with pytest.raises(CameraFileError, match="image_width"):
        load_camera(p)
    q = tmp_path / "camchain.yaml"
    q.write_text(KALIBR_T265.replace("resolution: [848, 800]", f"resolution: [{bad}, 800]", 1))
    with pytest.raises(CameraFileError, match=r"cam0/resolution\[0\]"):
        load_cameras(q)


def test_bad_values_are_camera_file_errors(tmp_path):
    q = tmp_path / "camchain.yaml"
    q.write_text(KALIBR_T265.replace("camera_model: pinhole", "camera_model: {}", 1))
    with pytest.raises(CameraFileError, match="cam0/camera_model"):
        load_cameras(q)
    q.write_text(KALIBR_T265.replace("- [0.0, 0.0, 0.0, 1.0]", "- [0.0, 0.0, 0.5, 1.0]", 1))
    with pytest.raises(CameraFileError, match=r"cam0/T_cam_imu.*last row"):
        camgeo.load_rig(q)
    p = tmp_path / "ost.yaml"
    p.write_text(ROS_PLUMB_BOB.replace("data: [415.12614, 0., 320.52373,", "data: [-415.12614, 0., 320.52373,"))
    with pytest.raises(CameraFileError, match=r"ost\.yaml.*fx"):
        load_camera(p)
    p.write_text(ROS_PLUMB_BOB.replace("rows: 3\n  cols: 3\n  data: [415", "rows: 3\n  cols: 4\n  data: [415"))
    with pytest.raises(CameraFileError, match=r"camera_matrix.*needs 12 values, got 9"):
        load_camera(p)


def test_huge_files_refused_before_parsing(tmp_path):
    from camgeo.io import MAX_FILE_BYTES

    p = tmp_path / "huge.yaml"
    with open(p, "wb") as fh:
        fh.write(b"%YAML:1.0\n")
        fh.truncate(MAX_FILE_BYTES + 1)
    with pytest.raises(CameraFileError, match="16 MiB"):
        detect_format(p)
    with pytest.raises(CameraFileError, match="16 MiB"):
        load_camera(p, format="opencv-file")
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 50000 + "]" * 50000)
    with pytest.raises(CameraFileError, match="deeper than 64"):
        load_camera(deep, format="camgeo-json")
    deep.write_text("a:\n" + "".join("  " * i + "- \n" for i in range(1, 200)))
    with pytest.raises(CameraFileError):
        load_camera(deep, format="kalibr")


def test_unknown_files_say_what_they_look_like(tmp_path):
    p = tmp_path / "imu.yaml"
    assert_file_error(load_camera, p, "imu0:\n  accelerometer_noise_density: 0.01\n  rostopic: /imu0\n  update_rate: 200.0\n",
                      r"looks like a Kalibr IMU file.*supported: .*orbslam3.*ros")
    assert_file_error(load_camera, p, "%YAML:1.0\nfoo: 1\nbar: [1, 2]\n",
                      r"looks like an OpenCV FileStorage YAML file with top-level keys foo, bar")


# ------------------------------------------------------------ rig geometry
def test_rig_composition_points_and_rays():
    cam = camgeo.Pinhole(width=64, height=48, fx=40.0, fy=40.0, cx=31.5, cy=23.5)
    rig = camgeo.Rig({"cam0": cam, "cam1": cam}, {("cam1", "cam0"): T_CAM1_CAM0, ("cam0", "imu"): T_CAM0_IMU})
    T = rig.transform("imu", "cam1")
    np.testing.assert_allclose(T, np.linalg.inv(T_CAM1_CAM0 @ T_CAM0_IMU), atol=1e-15)
    X = np.random.default_rng(0).normal(size=(5, 3))
    back = rig.transform_points(rig.transform_points(X, "imu", "cam1"), "cam1", "imu")
    np.testing.assert_allclose(back, X, atol=1e-14)
    r = rig.transform_rays(X, "cam0", "cam1")
    np.testing.assert_allclose(np.linalg.norm(r, axis=-1), np.linalg.norm(X, axis=-1))
    with pytest.raises(KeyError, match="no frame 'gps'"):
        rig.transform("gps", "cam0")
    with pytest.raises(ValueError, match="not rigid"):
        camgeo.Rig({"cam0": cam}, {("cam0", "imu"): np.diag([2.0, 1, 1, 1])})
    with pytest.raises(CameraFileError, match="holds no extrinsics"):
        import tempfile
        from pathlib import Path

        d = Path(tempfile.mkdtemp())
        save_camera(cam, d / "c.json")
        camgeo.load_rig(d / "c.json")


def test_colmap_rigs_from_pycolmap(tmp_path):
    pycolmap = pytest.importorskip("pycolmap")
    rec = pycolmap.Reconstruction()
    rec.add_camera(pycolmap.Camera(model="PINHOLE", width=320, height=200, params=[200.0, 201.0, 160.0, 100.0],
                                   camera_id=1))
    rec.add_camera(pycolmap.Camera(model="OPENCV_FISHEYE", width=640, height=480,
                                   params=[300.0, 301.0, 320.5, 240.5, 0.01, -0.002, 3e-4, -1e-5], camera_id=2))
    rig = pycolmap.Rig(rig_id=1)
    rig.add_ref_sensor(pycolmap.sensor_t(pycolmap.SensorType.CAMERA, 1))
    q = np.array([0.927, 0.1, 0.2, 0.3]) / np.linalg.norm([0.927, 0.1, 0.2, 0.3])  # w, x, y, z
    pose = pycolmap.Rigid3d(pycolmap.Rotation3d(q[[1, 2, 3, 0]]), np.array([0.5, -0.1, 0.02]))  # cam2_from_rig
    rig.add_sensor(pycolmap.sensor_t(pycolmap.SensorType.CAMERA, 2), pose)
    rec.add_rig(rig)
    rec.write_text(str(tmp_path))
    p = tmp_path / "rigs.txt"
    assert detect_format(p) == "colmap-rigs"
    r = camgeo.load_rig(p)
    assert r.names == ["cam1", "cam2"] and r["cam2"].model == "kannala_brandt"
    np.testing.assert_allclose(r.transform("cam2", "cam1"), np.vstack([pose.matrix(), [0, 0, 0, 1]]), atol=1e-14)
