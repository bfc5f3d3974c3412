"""Fuzzing: mutated camera files of every format load as cameras or fail with a
CameraFileError (never another exception), and no NumPy ``RuntimeWarning`` leaks from
loading or validating them (subnormal numbers such as ``5e-324`` are among the mutations).
Derandomized under CI=true (conftest's ``ci`` profile) and bounded to a few seconds per format."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import camgeo
from camgeo.io import CameraFileError, detect_format, load_cameras, save_camera
from tests.test_io_formats import (
    CAMODOCAL,
    KALIBR_T265,
    OPENVINS_EUROC,
    ORB_NEW_KB,
    ROS_PLUMB_BOB,
    T_B_C1,
    T_C1_C2,
    VINS_MAIN,
    _flow,
)

KB = camgeo.KannalaBrandt(width=848, height=800, fx=282.0, fy=280.7, cx=415.9, cy=396.6, k1=-0.003, k2=0.054,
                          k3=-0.051, k4=0.0107)
OCV = camgeo.OpenCV(width=640, height=480, fx=500.5, fy=501.25, cx=319.5, cy=239.25, k1=-0.2, k2=0.05, p1=1e-3,
                    p2=-2e-3, k3=0.01)
MEI = camgeo.Mei(width=640, height=480, fx=700.0, fy=699.0, cx=320.0, cy=240.0, xi=1.2, k1=-0.05, k2=0.01)

WRITTEN = {  # format -> (file name, camera camgeo writes)
    "camgeo-json": ("c.json", KB), "camgeo-yaml": ("c.yaml", KB), "colmap-text": ("cameras.txt", OCV.replace(k3=0.0)),
    "colmap-bin": ("cameras.bin", KB), "opencv-file": ("c.yaml", OCV), "kalibr": ("camchain.yaml", MEI),
    "basalt": ("calibration.json", KB), "nerfstudio": ("transforms.json", KB), "dac": ("sample.json", MEI),
    "ros": ("ost.yaml", OCV), "orbslam3": ("settings.yaml", KB),
}
HANDWRITTEN = {  # name -> (format, file name, text)
    "openvins": ("kalibr", "kalibr_imucam_chain.yaml", OPENVINS_EUROC),
    "kalibr-imucam": ("kalibr", "camchain-imucam.yaml", KALIBR_T265),
    "ros-ost": ("ros", "ost.yaml", ROS_PLUMB_BOB),
    "orbslam3-kb": ("orbslam3", "TUM-VI.yaml", ORB_NEW_KB.replace("{t12}", _flow(T_C1_C2)).replace("{tb1}",
                                                                                                   _flow(T_B_C1))),
    "camodocal-mei": ("camodocal", "cam0_mei.yaml", CAMODOCAL["MEI"]),
    "camodocal-kb": ("camodocal", "cam0_kb.yaml", CAMODOCAL["KANNALA_BRANDT"]),
    "vins": ("vins-fusion", "vins.yaml", VINS_MAIN.replace("{b0}", _flow(T_B_C1)).replace("{b1}", _flow(T_B_C1))),
    "opencv-xml": ("opencv-file", "calib.xml", None),
    "opencv-json": ("opencv-file", "calib.json", None),
}
TOKENS = [b"", b"-", b"1e20", b"1e308", b"-1e308", b".nan", b".inf", b"nan", b"NaN", b"18446744073709551615", b"0",
          b"-1", b"[", b"]", b"{", b"}", b":", b",", b"\n", b"   ", b"\t", b'"', b"'", b"!!opencv-matrix", b"\xff\xfe",
          b"null", b"~", b"&a", b"*a", b"<", b"</", b"%YAML:1.0\n", b"<!DOCTYPE x>", b"\x00", b"9" * 400]
NUMBER = re.compile(rb"-?\d+\.?\d*(?:[eE][-+]?\d+)?")


def _seed(tmp_path_factory, name):
    d = tmp_path_factory.mktemp(name)
    if name in WRITTEN:
        fname, cam = WRITTEN[name]
        save_camera(cam, d / fname, format=name)
        return name, d / fname, (d / fname).read_bytes()
    fmt, fname, text = HANDWRITTEN[name]
    if text is None:
        save_camera(OCV, d / fname, format="opencv-file")
    else:
        (d / fname).write_text(text)
    if fmt == "vins-fusion":
        (d / "cam0_mei.yaml").write_text(CAMODOCAL["MEI"])
        (d / "cam1_kb.yaml").write_text(CAMODOCAL["KANNALA_BRANDT"])
    return fmt, d / fname, (d / fname).read_bytes()


@st.composite
def mutations(draw, data: bytes) -> bytes:
    out = data
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["splice", "number", "truncate", "duplicate", "delete"]))
        n = len(out)
        if kind == "number" and NUMBER.search(out):
            spans = [m.span() for m in NUMBER.finditer(out)]
            a, b = spans[draw(st.integers(0, len(spans) - 1))]
            out = out[:a] + draw(st.sampled_from([b"1e20", b"-1e308", b"1e308", b"0", b"-0.0", b"nan", b".nan",
                                                 b".inf", b"18446744073709551615", b"5e-324", b"-1", b"1.5"])) + out[b:]
        elif kind == "truncate":
            out = out[:draw(st.integers(0, n))]
        elif kind == "duplicate" and n:
            lines = out.split(b"\n")
            i = draw(st.integers(0, len(lines) - 1))
            lines.insert(i, lines[i])
            out = b"\n".join(lines)
        elif kind == "delete" and n:
            a = draw(st.integers(0, n - 1))
            out = out[:a] + out[a + draw(st.integers(1, 40)):]
        else:
            a = draw(st.integers(0, n))
            out = out[:a] + draw(st.sampled_from(TOKENS)) + out[a + draw(st.integers(0, 3)):]
    return out


SEEDS = list(WRITTEN) + list(HANDWRITTEN)


@pytest.mark.parametrize("name", SEEDS)
def test_mutated_files_give_cameras_or_camera_file_errors(tmp_path_factory, name):
    fmt, path, data = _seed(tmp_path_factory, name)
    assert load_cameras(path, format=fmt)  # the seed itself is valid
    rig_format = fmt in ("kalibr", "basalt", "orbslam3", "vins-fusion")

    @settings(suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture], deadline=None)
    @given(mutations(data))
    def run(mutated):
        path.write_bytes(mutated)
        for call in ([lambda: load_cameras(path, format=fmt), lambda: detect_format(path)]
                     + ([lambda: camgeo.load_rig(path, format=fmt)] if rig_format else [])):
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error", RuntimeWarning)
                    out = call()
            except CameraFileError as exc:
                assert str(path) in str(exc) and "\n" not in str(exc).strip(), str(exc)
                continue
            if isinstance(out, dict):
                assert out and all(isinstance(c, camgeo.CameraModel) for c in out.values())
                for c in out.values():
                    assert all(np.isfinite(v) for v in c.params.values()) and 0 < c.width <= camgeo.io.MAX_IMAGE_SIDE
            elif isinstance(out, camgeo.Rig):
                assert all(np.isfinite(T).all() for T in out.transforms.values())
            else:
                assert isinstance(out, str)

    run()


@pytest.mark.parametrize("name", SEEDS)
def test_every_number_subnormal_or_extreme(tmp_path_factory, name):
    """Each number of the file in turn set to a subnormal, tiny or huge value: a camera or a CameraFileError
    naming the file, and never a NumPy RuntimeWarning (a subnormal OpenCV k3 / k6 used to overflow the
    companion matrix of its polynomials: "Array must not contain infs or NaNs", or a warning)."""
    fmt, path, data = _seed(tmp_path_factory, name)
    for a, b in [m.span() for m in NUMBER.finditer(data)]:
        for token in (b"5e-324", b"1e-310", b"-1e-310", b"1e12"):
            path.write_bytes(data[:a] + token + data[b:])
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("error", RuntimeWarning)
                    load_cameras(path, format=fmt)
            except CameraFileError as exc:
                assert str(path) in str(exc) and "must not contain infs" not in str(exc), str(exc)
