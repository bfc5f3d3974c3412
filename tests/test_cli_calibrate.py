"""``camgeo calibrate``: photos rendered by camgeo itself -> a camera file, a text report and a figure."""

from __future__ import annotations

import numpy as np
import pytest

cv2 = pytest.importorskip("cv2")
pytest.importorskip("scipy")

import camgeo  # noqa: E402
from camgeo.calib.synthetic import board_pose, render_board  # noqa: E402
from camgeo.cli import main  # noqa: E402

TRUE = camgeo.KannalaBrandt(width=400, height=300, fx=130, fy=130, cx=199.5, cy=149.5, k1=0.02, k2=-0.01,
                            k3=0.002, k4=0.0)
BOARD = camgeo.Board.charuco(8, 6, 0.04, 0.03)
SPEC = "charuco:8x6:0.04:0.03"


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    root = tmp_path_factory.mktemp("calib_photos")
    rng = np.random.default_rng(1)
    for i, off in enumerate((0, 25, 40, 55, 15, 45, 30, 60)):
        R, t = board_pose(BOARD, off, 0.3, azimuth_deg=45 * i + rng.uniform(0, 30), tilt_deg=rng.uniform(15, 40),
                          tilt_azimuth_deg=rng.uniform(0, 360), roll_deg=rng.uniform(-20, 20))
        img, _ = render_board(BOARD, TRUE, R, t, noise=1.0, blur_px=0.4, supersample=16, rng=i)
        cv2.imwrite(str(root / f"v{i}.png"), img)
    return root


def _dense_error(cam: camgeo.CameraModel, truth: camgeo.CameraModel) -> float:
    """RMS pixel distance between the true camera's pixels and the estimate's projection of their rays
    (pixels within 70 degrees of the axis: where the photos put corners)."""
    u, v = np.meshgrid(np.linspace(0, truth.width - 1, 40), np.linspace(0, truth.height - 1, 30))
    px = np.stack([u.ravel(), v.ravel()], -1)
    rays, ok = truth.unproject(px)
    ok &= rays[:, 2] > np.cos(np.radians(70))
    proj, pok = cam.project(rays[ok])
    return float(np.sqrt(np.mean(np.sum((proj[pok] - px[ok][pok]) ** 2, -1))))


def test_calibrate_writes_camera_report_and_figure(photos, tmp_path, capsys):
    out = tmp_path / "res" / "cam.yaml"
    assert main(["calibrate", str(photos), "--board", SPEC, "--model", "kb", "-o", str(out), "--quiet"]) == 0
    cam = camgeo.load_camera(out)
    assert cam.model == "kannala_brandt" and cam.size == TRUE.size
    # the file holds what the library computes from the same photos (up to the file's 10 digits) ...
    lib = camgeo.calibrate(sorted(photos.glob("*.png")), BOARD, model="kannala_brandt").camera
    np.testing.assert_allclose([cam.params[n] for n in cam.param_names], [lib.params[n] for n in lib.param_names],
                               rtol=1e-8, atol=1e-10)
    # ... and it is the true lens to a fraction of a pixel.  The limit is the data, not the CLI: 8 views of
    # ~27 corners detected to ~0.1 px (ChArUco on 400x300 renders) give 0.42 px over the rays within 70 deg
    # (most of that is the focal length's 2-sigma estimate error, fx std 0.3 px); a wrong file or model
    # is off by pixels.
    assert _dense_error(cam, TRUE) < 1.0
    report = (tmp_path / "res" / "cam_report.txt").read_text()
    assert "kannala_brandt calibration: 8 views used" in report and str(photos / "v7.png") in report
    pytest.importorskip("matplotlib")
    png = cv2.imread(str(tmp_path / "res" / "cam_report.png"))
    assert png is not None and png.shape[0] > 400


def test_several_models_print_the_ranking_and_write_the_best(photos, tmp_path, capsys):
    out = tmp_path / "cam.json"
    rc = main(["calibrate", str(photos / "*.png"), "--board", SPEC, "--model", "kb", "--model", "pinhole",
               "-o", str(out), "--no-report"])
    assert rc == 0
    text = capsys.readouterr().out
    assert "held-out rms px" in text and "kannala_brandt" in text and "pinhole" in text
    assert camgeo.load_camera(out).model == "kannala_brandt"  # a pinhole cannot match this fisheye
    assert not (tmp_path / "cam_report.png").exists()


def test_no_board_in_any_photo_is_one_line(tmp_path, capsys):
    for i in range(2):
        cv2.imwrite(str(tmp_path / f"blank{i}.png"), np.full((300, 400), 128, np.uint8))
    rc = main(["calibrate", str(tmp_path), "--board", SPEC, "-o", str(tmp_path / "c.yaml"), "--quiet"])
    err = capsys.readouterr().err.strip()
    assert rc == 1 and "no charuco found in any of the 2 photos" in err and "\n" not in err


def test_bad_inputs_are_named(photos, tmp_path, capsys):
    assert main(["calibrate", str(photos), "--board", "charuco:8x6", "-o", str(tmp_path / "c.yaml")]) == 2
    assert "--board" in capsys.readouterr().err
    assert main(["calibrate", str(photos), "--board", "nonsense", "-o", str(tmp_path / "c.yaml")]) == 2
    assert "--board 'nonsense'" in capsys.readouterr().err
    (tmp_path / "notes.png").write_text("not an image")
    assert main(["calibrate", str(tmp_path / "notes.png"), "--board", SPEC, "-o", str(tmp_path / "c.yaml")]) == 1
    assert "notes.png" in capsys.readouterr().err
    assert main(["calibrate", str(tmp_path / "nope"), "--board", SPEC, "-o", str(tmp_path / "c.yaml")]) == 1
    assert "no such photo" in capsys.readouterr().err


def test_photos_of_different_sizes_are_refused(photos, tmp_path, capsys):
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), cv2.resize(cv2.imread(str(photos / "v0.png")), (200, 150)))
    rc = main(["calibrate", str(photos / "v1.png"), str(small), "--board", SPEC, "-o", str(tmp_path / "c.yaml"),
               "--quiet"])
    err = capsys.readouterr().err
    assert rc == 1 and "one size" in err and "small.png" in err
