"""camgeo's own OpenCV FileStorage reader/writer: OpenCV's YAML quirks, XML safety,
limits checked before allocation, and files camgeo writes loading in cv2.FileStorage."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import camgeo
from camgeo.io import CameraFileError, load_camera
from camgeo.io import _filestorage as fs

# The quirks of hand-written settings files that OpenCV's parser accepts (ORB-SLAM3,
# VINS-Fusion, OpenVINS style): no space after ':', comments with tabs, numbers like
# 3.e-03, flow sequences over several lines, a directive comment, dt: f.
QUIRKS = """%YAML:1.0 # the file type must be on the first line
---
Camera.type: "KannalaBrandt8"
Camera.fx: 190.97847715128717
Viewer.PointSize:2
IMU.AccWalk: 3.e-03 # 3.0000e-3
# Scale factor between levels in the scale pyramid \t
LEFT.D: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data:[-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05, 0.0]
Tbc: !!opencv-matrix
   rows: 4
   cols: 4
   dt: f
   data: [0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975,
         0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768,
        -0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949,
         0.0, 0.0, 0.0, 1.0]
rostopic: /cam0/image_raw
hexval: 0x1F
big: .Inf
small: -.inf
cam0:
  T_imu_cam: #rotation from camera to IMU
    - [1.0, 0.0, 0.0, 0.5]
    - [0, 0, 0, 1]
  resolution: [752, 480]
cam1:
  T_cn_cnm1:
  - [1, 2]
  - [3, 4]
projection_parameters:
   mu: 190.9
   u0: 254.9
quoted: 'it''s'
flowmap: {a: 1, b: [2, 3]}
"""


def test_opencv_yaml_quirks():
    d = fs.parse_yaml("q.yaml", QUIRKS)
    assert d["Camera.type"] == "KannalaBrandt8" and d["Viewer.PointSize"] == 2 and d["IMU.AccWalk"] == 0.003
    assert d["LEFT.D"].shape == (1, 5) and d["LEFT.D"][0, 3] == 1.76187114e-05
    assert d["Tbc"].shape == (4, 4) and d["Tbc"][1, 0] == 0.999557249008 and d["Tbc"][3, 3] == 1.0
    assert d["rostopic"] == "/cam0/image_raw" and d["hexval"] == 31
    assert d["big"] == np.inf and d["small"] == -np.inf
    assert d["cam0"]["T_imu_cam"] == [[1.0, 0.0, 0.0, 0.5], [0, 0, 0, 1]] and d["cam0"]["resolution"] == [752, 480]
    assert d["cam1"]["T_cn_cnm1"] == [[1, 2], [3, 4]]  # a sequence at its key's indentation
    assert d["projection_parameters"] == {"mu": 190.9, "u0": 254.9}
    assert d["quoted"] == "it's" and d["flowmap"] == {"a": 1, "b": [2, 3]}


def test_numbers_as_opencv_reads_them():
    # strtod/strtoll(base 0) semantics; anything else is a string
    assert [fs.scalar(t) for t in ("1", "-2", "+3", "010", "0x10", "1.", ".5", "1e-5", "1.5E+3", ".NaN")][:9] == [
        1, -2, 3, 8, 16, 1.0, 0.5, 1e-05, 1500.0]
    assert np.isnan(fs.scalar(".nan"))
    assert fs.scalar("PinHole") == "PinHole" and fs.scalar("3dcam") == "3dcam" and fs.scalar("1_0") == "1_0"


@pytest.mark.parametrize("text,where,msg", [
    ("%YAML:1.0\nm: !!opencv-matrix\n   rows: 2\n   cols: 2\n   dt: d\n   data: [1, 2\n      3, 4]\n",
     "line 7", "missing ','"),
    ("%YAML:1.0\nm: !!opencv-matrix\n   rows: 3\n   cols: 4\n   dt: d\n   data: [1, 2, 3, 4, 5, 6, 7, 8, 9]\n",
     "line 2", r"3 x 4 \(dt d\) needs 12 values, got 9"),
    ("%YAML:1.0\nm: !!opencv-matrix\n   rows: 1e20\n   cols: 1\n   dt: d\n   data: [1]\n",
     "line 2", "non-negative integers"),
    ("%YAML:1.0\nm: !!opencv-matrix\n   rows: 100000000\n   cols: 100000\n   dt: d\n   data: [1]\n",
     "line 2", "exceeds the limit"),
    ("%YAML:1.0\nm: !!opencv-matrix\n   rows: 1\n   cols: 1\n   dt: q\n   data: [1]\n", "line 2", "dt='q'"),
    ("%YAML:1.0\na: 1\n\tb: 2\n", "line 3", "tab character"),
    ("%YAML:1.0\na: [1, 2\n", "line 2", "unterminated"),
    ("%YAML:1.0\na: \"abc\n", "line 2", "unterminated string"),
    ("%YAML:1.0\na: 1\na: 2\n", "line 3", "duplicate key"),
    ("%YAML:1.0\na: 1\n   b: 2\n", "line 3", "indentation"),
    ("%YAML:1.0\na: &x 1\n", "line 2", "anchors"),
    ("%YAML:1.0\na: |\n  text\n", "line 2", "multi-line"),
    ("%YAML:2.0\na: 1\n", "line 1", "unsupported YAML version"),
    ("%YAML:1.0\na: [1, 2] 3\n", "line 2", "unexpected text"),
    ("%YAML:1.0\n" + "a: " + "[" * 100 + "]" * 100 + "\n", "line 2", "nesting deeper than 64"),
])
def test_yaml_errors_name_the_line(text, where, msg):
    with pytest.raises(CameraFileError, match=msg) as exc:
        fs.parse_yaml("bad.yaml", text)
    assert exc.value.where.startswith(where) and "bad.yaml" in str(exc.value)


def test_empty_and_truncated_files(tmp_path):
    for body in (b"", b"%YAML:1.0\n", b"%YAML:1.0\n---\n", b'<?xml version="1.0"?>\n<opencv_storage>\n<a>1',
                 b'<?xml version="1.0"?>\n', b"%YAML:1.0\ncamera_matrix: !!opencv-matrix\n   rows: 3\n"):
        p = tmp_path / "cam.yaml"
        p.write_bytes(body)
        with pytest.raises(CameraFileError):
            load_camera(p, format="opencv-file")


def test_xml_reader_and_its_safety(tmp_path):
    xml = textwrap.dedent("""\
        <?xml version="1.0"?>
        <opencv_storage>
        <image_Width>640</image_Width>
        <image_Height>480</image_Height>
        <Camera_Matrix type_id="opencv-matrix">
        <rows>3</rows>
        <cols>3</cols>
        <dt>d</dt>
        <data>
         6.5746697944293521e+002 0. 3.1950000000000000e+002 0.
         6.5746697944293521e+002 2.3950000000000000e+002 0. 0. 1.</data></Camera_Matrix>
        <Distortion_Coefficients type_id="opencv-matrix">
        <rows>5</rows>
        <cols>1</cols>
        <dt>d</dt>
        <data>
         -4.1802327176423804e-001 5.0715244063187526e-001 0. 0.
         -5.7843597214487474e-001</data></Distortion_Coefficients>
        <calibration_Time>"Thu Jan  1 00:00:00 2015"</calibration_Time>
        <points><_>1 2</_><_>3 4</_></points>
        </opencv_storage>
        """)
    p = tmp_path / "out_camera_data.xml"
    p.write_text(xml)
    d = fs.parse(p, p.read_bytes())
    assert d["calibration_Time"] == "Thu Jan  1 00:00:00 2015" and d["points"] == [[1, 2], [3, 4]]
    # the old OpenCV calibration tutorial's capitalised keys
    assert load_camera(p) == camgeo.OpenCV(width=640, height=480, fx=657.46697944293521, fy=657.46697944293521,
                                           cx=319.5, cy=239.5, k1=-0.41802327176423804, k2=0.50715244063187526,
                                           k3=-0.57843597214487474)
    bomb = ('<?xml version="1.0"?>\n<!DOCTYPE lolz [<!ENTITY lol "lol"><!ENTITY lol2 "&lol;&lol;&lol;">]>\n'
            "<opencv_storage><a>&lol2;</a></opencv_storage>\n")
    p.write_text(bomb)
    with pytest.raises(CameraFileError, match="DOCTYPE"):
        fs.parse(p, p.read_bytes())
    p.write_text('<?xml version="1.0"?>\n<opencv_storage><a>1</b></opencv_storage>\n')
    with pytest.raises(CameraFileError, match=r"invalid XML") as exc:
        fs.parse(p, p.read_bytes())
    assert exc.value.where.startswith("line 2")
    p.write_text('<?xml version="1.0"?>\n<opencv_storage>' + "<a>" * 80 + "</a>" * 80 + "</opencv_storage>")
    with pytest.raises(CameraFileError, match="deeper than 64"):
        fs.parse(p, p.read_bytes())


def test_json_dialect_and_depth():
    doc = {"K": {"type_id": "opencv-matrix", "rows": 1, "cols": 2, "dt": "d", "data": [1.5, 2]}}
    assert fs.parse_json("a.json", doc)["K"].tolist() == [[1.5, 2.0]]
    with pytest.raises(CameraFileError, match="base64"):
        fs.parse_json("a.json", {"K": "$base64$AAAA"})


def test_reading_never_imports_cv2(tmp_path):
    p = tmp_path / "calib.yaml"
    p.write_text(fs.dump_yaml([("image_width", 640), ("image_height", 480), ("camera_matrix", np.eye(3) * [1, 1, 1]),
                               ("distortion_coefficients", np.zeros((5, 1)))]))
    code = ("import sys; sys.modules['cv2'] = None\n"
            "import camgeo\n"
            f"cam = camgeo.load_camera({str(p)!r})\n"
            "assert cam.model == 'opencv' and cam.fx == 1, cam\n"
            "camgeo.save_camera(cam, " + repr(str(tmp_path / "out.xml")) + ")\n"
            "print(camgeo.io.CameraFileError.__name__)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "CameraFileError"
    # camgeo.io is reachable as an attribute before anything imported it
    out = subprocess.run([sys.executable, "-c", "import camgeo; print(camgeo.io.CameraFileError.__name__)"],
                         capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "CameraFileError"


def test_files_camgeo_writes_load_in_cv2(tmp_path):
    cv2 = pytest.importorskip("cv2")
    K = np.array([[500.25, 0.0, 320.5], [0.0, 505.0, 240.125], [0.0, 0.0, 1.0]])
    D = np.array([-0.21, 0.05, 1e-3, -2e-3, 0.01, 1e-17, -3.5e-300, 0.0])
    ent = [("camera_model", "opencv"), ("image_width", 640), ("camera_matrix", K), ("distortion_coefficients", D),
           ("name", 'a "quoted" \\ <&> name'), ("list", [1.5, 2, 3]), ("nested", {"T": np.eye(4), "n": -7}),
           ("rows", [[1, 2.5], [3, 4]])]
    for ext, dump in ((".yaml", fs.dump_yaml), (".xml", fs.dump_xml), (".json", fs.dump_json)):
        p = tmp_path / f"ours{ext}"
        p.write_text(dump(ent))
        f = cv2.FileStorage(str(p), cv2.FILE_STORAGE_READ)  # our own well-formed file
        try:
            np.testing.assert_array_equal(f.getNode("camera_matrix").mat(), K)
            np.testing.assert_array_equal(f.getNode("distortion_coefficients").mat().ravel(), D)
            assert f.getNode("name").string() == 'a "quoted" \\ <&> name'
            assert f.getNode("image_width").real() == 640 and f.getNode("list").at(0).real() == 1.5
            np.testing.assert_array_equal(f.getNode("nested").getNode("T").mat(), np.eye(4))
            assert f.getNode("rows").at(0).at(1).real() == 2.5
        finally:
            f.release()
        back = fs.parse(p, p.read_bytes())  # and the round trip through camgeo is exact
        np.testing.assert_array_equal(back["camera_matrix"], K)
        np.testing.assert_array_equal(back["distortion_coefficients"].ravel(), D)
        assert back["name"] == 'a "quoted" \\ <&> name' and back["rows"] == [[1, 2.5], [3, 4]]


def test_files_cv2_writes_are_read(tmp_path):
    cv2 = pytest.importorskip("cv2")
    for ext in (".yaml", ".xml", ".json"):
        p = tmp_path / f"cv{ext}"
        f = cv2.FileStorage(str(p), cv2.FILE_STORAGE_WRITE)
        f.write("K", np.array([[500.0, 0, 320.5], [0, 505, 240.25], [0, 0, 1]]))
        f.write("s", "hello world")
        f.write("x", 1e-5)
        f.write("m3", np.arange(12.0).reshape(2, 2, 3))
        f.write("nd", np.arange(16.0).reshape(2, 2, 2, 2))
        f.write("i", np.arange(6, dtype=np.int32).reshape(2, 3))
        f.release()
        d = fs.parse(p, p.read_bytes())
        assert d["K"][1, 1] == 505 and d["s"] == "hello world" and d["x"] == 1e-5
        np.testing.assert_array_equal(d["m3"], np.arange(12.0).reshape(2, 2, 3))
        np.testing.assert_array_equal(d["nd"], np.arange(16.0).reshape(2, 2, 2, 2))
        np.testing.assert_array_equal(d["i"], np.arange(6).reshape(2, 3))
