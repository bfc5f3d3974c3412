"""from_colmap / to_colmap for every COLMAP camera model, against pycolmap.

COLMAP puts pixel centres at +0.5, so camgeo pixels are pycolmap pixels - 0.5.
pycolmap is the oracle only where it is right: z > 0, and for the fisheye
families (OPENCV_FISHEYE & co, THIN_PRISM_FISHEYE, RAD_TAN_THIN_PRISM_FISHEYE)
rays below 90 degrees -- its ``atan(r / z)`` folds the back hemisphere onto the
front and ``cam_ray_from_img`` cannot return rays past 90 degrees.  EUCM is
compared below 90 degrees too (COLMAP rejects larger angles by default).  Past
90 degrees the model files test closed forms and round trips.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import assert_matches_pycolmap

import camgeo
from camgeo.colmap import COLMAP_MODELS

pycolmap = pytest.importorskip("pycolmap")

W, H = 800, 600
DEG = math.pi / 180

#: COLMAP name -> (params in COLMAP order, largest incidence in degrees where pycolmap is right)
PARAMS = {
    "SIMPLE_PINHOLE": ([510.0, 400.7, 300.2], 60.0),
    "PINHOLE": ([510.0, 512.5, 400.7, 300.2], 60.0),
    "SIMPLE_RADIAL": ([510.0, 400.7, 300.2, -0.08], 45.0),
    "RADIAL": ([510.0, 400.7, 300.2, -0.08, 0.01], 45.0),
    "OPENCV": ([510.0, 512.5, 400.7, 300.2, -0.2, 0.05, 1e-3, -8e-4], 45.0),
    "OPENCV_FISHEYE": ([300.0, 301.5, 400.7, 300.2, 0.03, -0.004, 2e-4, -1e-5], 88.0),
    "FULL_OPENCV": (
        [510.0, 512.5, 400.7, 300.2, -0.2, 0.05, 1e-3, -8e-4, -0.01, 0.02, 3e-3, 1e-3], 45.0),
    "FOV": ([300.0, 301.5, 400.7, 300.2, 0.9], 85.0),
    "SIMPLE_RADIAL_FISHEYE": ([300.0, 400.7, 300.2, 0.03], 88.0),
    "RADIAL_FISHEYE": ([300.0, 400.7, 300.2, 0.03, -0.004], 88.0),
    "THIN_PRISM_FISHEYE": (
        [300.0, 301.5, 400.7, 300.2, 0.03, -0.004, 4e-4, -3e-4, 2e-4, -1e-5, 5e-4, -4e-4], 88.0),
    "RAD_TAN_THIN_PRISM_FISHEYE": (
        [300.0, 301.5, 400.7, 300.2, 0.03, -0.004, 2e-4, -1e-5, 1e-6, -1e-7,
         4e-4, -3e-4, 5e-4, -1e-4, -4e-4, 1e-4], 88.0),
    "SIMPLE_DIVISION": ([350.0, 400.7, 300.2, -0.15], 85.0),
    "DIVISION": ([350.0, 351.0, 400.7, 300.2, -0.15], 85.0),
    "SIMPLE_FISHEYE": ([300.0, 400.7, 300.2], 88.0),
    "FISHEYE": ([300.0, 301.5, 400.7, 300.2], 88.0),
    "EUCM": ([300.0, 301.5, 400.7, 300.2, 0.6, 1.1], 85.0),
    "EQUIRECTANGULAR": ([float(W), float(H)], 179.0),
}

EXPECTED_CLASS = {
    "SIMPLE_PINHOLE": "Pinhole", "PINHOLE": "Pinhole", "SIMPLE_RADIAL": "OpenCV", "RADIAL": "OpenCV",
    "OPENCV": "OpenCV", "FULL_OPENCV": "OpenCV", "OPENCV_FISHEYE": "KannalaBrandt",
    "SIMPLE_RADIAL_FISHEYE": "KannalaBrandt", "RADIAL_FISHEYE": "KannalaBrandt",
    "SIMPLE_FISHEYE": "KannalaBrandt", "FISHEYE": "KannalaBrandt", "FOV": "FieldOfView",
    "THIN_PRISM_FISHEYE": "ThinPrismFisheye", "RAD_TAN_THIN_PRISM_FISHEYE": "Fisheye624",
    "SIMPLE_DIVISION": "Division", "DIVISION": "Division", "EUCM": "ExtendedUnified",
    "EQUIRECTANGULAR": "Equirectangular",
}


def test_every_colmap_model_is_covered() -> None:
    names = {n for n in dir(pycolmap.CameraModelId) if n.isupper() and n != "INVALID"}
    assert names == set(COLMAP_MODELS) == set(PARAMS)
    for name, (mid, pnames) in COLMAP_MODELS.items():
        assert int(getattr(pycolmap.CameraModelId, name).value) == mid
        info = pycolmap.Camera(model=name, width=W, height=H, params=PARAMS[name][0]).params_info
        assert [s.strip() for s in info.split(",")] == list(pnames)


def directions(rng: np.random.Generator, n: int, max_deg: float) -> np.ndarray:
    c = rng.uniform(math.cos(max_deg * DEG), 1.0, n)
    s = np.sqrt(1 - c * c)
    ph = rng.uniform(0, 2 * math.pi, n)
    return np.stack([s * np.cos(ph), s * np.sin(ph), c], -1)


@pytest.mark.parametrize("name", list(PARAMS))
def test_from_colmap_matches_pycolmap(name: str, rng: np.random.Generator) -> None:
    params, max_deg = PARAMS[name]
    cam = camgeo.from_colmap(name, params, W, H)
    assert type(cam).__name__ == EXPECTED_CLASS[name]
    pc = pycolmap.Camera(model=name, width=W, height=H, params=params)
    pts = directions(rng, 1000, max_deg) * rng.uniform(0.5, 20.0, (1000, 1))
    assert_matches_pycolmap(cam, pc, pts)


def test_equirectangular_full_sphere_matches_pycolmap(rng: np.random.Generator) -> None:
    """COLMAP's EQUIRECTANGULAR is right on the whole sphere (its own cam_ray_from_img)."""
    cam = camgeo.from_colmap("EQUIRECTANGULAR", [W, H / 2], W, H // 2)
    pc = pycolmap.Camera(model="EQUIRECTANGULAR", width=W, height=H // 2, params=[W, H / 2])
    v = rng.normal(size=(1000, 3))
    uv, ok = cam.project(v)
    assert ok.all() and np.abs(uv - (pc.img_from_cam(v) - 0.5)).max() < 1e-9
    rays, _ = cam.unproject(uv)
    assert np.abs(rays - pc.cam_ray_from_img(uv + 0.5)).max() < 1e-12


@pytest.mark.parametrize("name", list(PARAMS))
def test_round_trip_colmap_camgeo_colmap(name: str) -> None:
    params, _ = PARAMS[name]
    cam = camgeo.from_colmap(name, params, W, H)
    back = camgeo.to_colmap(cam)
    assert back[0] == name
    assert back[2:] == (W, H)
    assert np.allclose(back[1], params, rtol=1e-15, atol=1e-12)
    assert camgeo.from_colmap(*back) == cam


def test_principal_point_shift() -> None:
    cam = camgeo.from_colmap("PINHOLE", [500.0, 500.0, 320.0, 240.0], 640, 480)
    assert (cam.cx, cam.cy) == (319.5, 239.5)
    # COLMAP's image centre (W/2, H/2) is camgeo's ((W-1)/2, (H-1)/2)
    uv, _ = cam.project(np.array([0.0, 0.0, 1.0]))
    assert uv.tolist() == [319.5, 239.5]


@pytest.mark.parametrize(
    "cam,expected",
    [
        (camgeo.Pinhole(W, H, fx=500.0, fy=500.0, cx=399.5, cy=299.5), "SIMPLE_PINHOLE"),
        (camgeo.Pinhole(W, H, fx=500.0, fy=501.0, cx=399.5, cy=299.5), "PINHOLE"),
        (camgeo.OpenCV(W, H, fx=500.0, fy=500.0, cx=399.5, cy=299.5), "SIMPLE_RADIAL"),
        (camgeo.OpenCV(W, H, fx=500.0, fy=500.0, cx=399.5, cy=299.5, k2=0.01), "RADIAL"),
        (camgeo.OpenCV(W, H, fx=500.0, fy=501.0, cx=399.5, cy=299.5, k1=0.1), "OPENCV"),
        (camgeo.OpenCV(W, H, fx=500.0, fy=500.0, cx=399.5, cy=299.5, p2=1e-3), "OPENCV"),
        (camgeo.OpenCV(W, H, fx=500.0, fy=500.0, cx=399.5, cy=299.5, k3=1e-3), "FULL_OPENCV"),
        (camgeo.OpenCV(W, H, fx=500.0, fy=500.0, cx=399.5, cy=299.5, k6=1e-3), "FULL_OPENCV"),
        (camgeo.KannalaBrandt(W, H, fx=300.0, fy=300.0, cx=399.5, cy=299.5), "SIMPLE_FISHEYE"),
        (camgeo.KannalaBrandt(W, H, fx=300.0, fy=301.0, cx=399.5, cy=299.5), "FISHEYE"),
        (camgeo.KannalaBrandt(W, H, fx=300.0, fy=300.0, cx=399.5, cy=299.5, k1=0.1), "SIMPLE_RADIAL_FISHEYE"),
        (camgeo.KannalaBrandt(W, H, fx=300.0, fy=300.0, cx=399.5, cy=299.5, k2=0.1), "RADIAL_FISHEYE"),
        (camgeo.KannalaBrandt(W, H, fx=300.0, fy=301.0, cx=399.5, cy=299.5, k1=0.1), "OPENCV_FISHEYE"),
        (camgeo.KannalaBrandt(W, H, fx=300.0, fy=300.0, cx=399.5, cy=299.5, k4=0.1), "OPENCV_FISHEYE"),
        (camgeo.Division(W, H, fx=300.0, fy=300.0, cx=399.5, cy=299.5, k=0.1), "SIMPLE_DIVISION"),
        (camgeo.Division(W, H, fx=300.0, fy=302.0, cx=399.5, cy=299.5, k=0.1), "DIVISION"),
        (camgeo.Equirectangular.full(300), "EQUIRECTANGULAR"),
    ],
)
def test_to_colmap_picks_simplest_exact_model(cam, expected: str) -> None:
    name, params, w, h = camgeo.to_colmap(cam)
    assert name == expected and (w, h) == cam.size
    assert camgeo.from_colmap(name, params, w, h) == cam
    # the chosen COLMAP camera projects like ours (+0.5 px)
    pc = pycolmap.Camera(model=name, width=w, height=h, params=params)
    pts = np.array([[0.1, -0.2, 1.0], [0.3, 0.25, 1.0]])
    assert np.abs(cam.project(pts)[0] - (pc.img_from_cam(pts) - 0.5)).max() < 1e-9


def test_to_colmap_rejects_what_colmap_cannot_represent() -> None:
    for extra in ("s1", "s2", "s3", "s4", "tau_x", "tau_y"):
        cam = camgeo.OpenCV(W, H, fx=500.0, fy=500.0, cx=399.5, cy=299.5, **{extra: 0.01})
        with pytest.raises(ValueError, match=extra):
            camgeo.to_colmap(cam)
    mei = camgeo.Mei(W, H, fx=300.0, fy=300.0, cx=399.5, cy=299.5, xi=0.8)
    with pytest.raises(ValueError, match="Mei"):
        camgeo.to_colmap(mei)
    patch = camgeo.Equirectangular.patch(300, 100, 200, lat=0.3)
    with pytest.raises(ValueError, match="EQUIRECTANGULAR"):
        camgeo.to_colmap(patch)
    with pytest.raises(TypeError, match="camera"):
        camgeo.to_colmap("OPENCV")


def test_names_case_insensitive_and_ids() -> None:
    params = PARAMS["OPENCV"][0]
    ref = camgeo.from_colmap("OPENCV", params, W, H)
    assert camgeo.from_colmap("opencv", params, W, H) == ref
    assert camgeo.from_colmap(" OpenCV ", params, W, H) == ref
    assert camgeo.from_colmap(4, params, W, H) == ref
    assert camgeo.from_colmap("4", params, W, H) == ref
    assert camgeo.from_colmap(pycolmap.CameraModelId.OPENCV, params, W, H) == ref
    for name, (mid, _) in COLMAP_MODELS.items():
        assert camgeo.from_colmap(mid, PARAMS[name][0], W, H) == camgeo.from_colmap(name, PARAMS[name][0], W, H)


def test_bad_inputs_name_the_problem() -> None:
    with pytest.raises(ValueError, match="model_name"):
        camgeo.from_colmap("OPENCV5", [1.0], W, H)
    with pytest.raises(ValueError, match="model_name"):
        camgeo.from_colmap(99, [1.0], W, H)
    with pytest.raises(ValueError, match="params"):
        camgeo.from_colmap("OPENCV", [500.0, 500.0, 320.0, 240.0], W, H)
    with pytest.raises(TypeError, match="params"):
        camgeo.from_colmap("PINHOLE", ["a", "b", "c", "d"], W, H)
    with pytest.raises(ValueError, match="w"):
        camgeo.from_colmap("FOV", [300.0, 300.0, 400.0, 300.0, 4.0], W, H)
    with pytest.raises(ValueError, match="fx"):
        camgeo.from_colmap("PINHOLE", [-1.0, 300.0, 400.0, 300.0], W, H)
