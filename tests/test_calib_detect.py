"""Board detection on photos rendered by camgeo.calib.synthetic: accuracy against the true corners through
pinhole, Kannala-Brandt (238 degrees) and Mei (238 degrees) cameras, boards 0-95 degrees off-axis with a
nominal camera, noise and blur, photos without a board, bad images; the renderer and its poses.

Tolerances are measured first (``docs/geometry/boards.md`` has the table and the script) and set with a
margin of about two: sharp pinhole renders give median corner errors of 0.011-0.026 px (largest 0.19),
the fisheyes 0.02-0.06 px (largest 0.27).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import requires_cv2

import camgeo
from camgeo.calib.board import Board
from camgeo.calib.synthetic import board_pose, random_board_pose, render_board

pytestmark = requires_cv2

PIN = camgeo.Pinhole(480, 360, fx=420, fy=420, cx=239.5, cy=179.5)
KB = camgeo.KannalaBrandt(640, 480, fx=140, fy=140, cx=319.5, cy=239.5, k1=0.03, k2=-0.006, k3=0.001, k4=0.0)
MEI = camgeo.Mei(640, 480, fx=300, fy=300, cx=319.5, cy=239.5, xi=1.2, k1=-0.1, k2=0.01, p1=0.0, p2=0.0)
BOARDS = {
    "chessboard": Board.chessboard(8, 5, 0.05),
    "charuco": Board.charuco(6, 4, 0.07, 0.052),
    "aprilgrid": Board.aprilgrid(4, 3, 0.07, 0.3),
}


def _errors(det, truth):
    """Pixel errors of the detected corners; every detected id must be a visible corner of the truth."""
    common, ia, ib = np.intersect1d(det.ids, truth.ids, return_indices=True)
    assert len(common) == len(det), "detected ids that the board does not show"
    np.testing.assert_array_equal(det.object_points, truth.object_points[ib])
    return np.linalg.norm(det.image_points[ia] - truth.image_points[ib], axis=1)


def test_fisheye_cameras_are_wider_than_190_degrees():
    assert math.degrees(KB.fov().horizontal) > 190 and math.degrees(MEI.fov().horizontal) > 190


@pytest.mark.parametrize("cam, dist, off_axis", [(PIN, 0.7, 5), (KB, 0.3, 0), (KB, 0.3, 50), (MEI, 0.3, 50)],
                         ids=["pinhole", "kb-centre", "kb-50deg", "mei-50deg"])
@pytest.mark.parametrize("kind", list(BOARDS))
def test_sharp_renders_detected_to_a_few_hundredths_of_a_pixel(kind, cam, dist, off_axis):
    b = BOARDS[kind]
    R, t = board_pose(b, off_axis, dist, azimuth_deg=30, tilt_deg=30, tilt_azimuth_deg=100, roll_deg=-10)
    img, truth = render_board(b, cam, R, t)
    assert len(truth) == len(b)  # the whole board is in view
    det = b.detect(img)
    e = _errors(det, truth)
    least = {"chessboard": len(b), "charuco": len(b), "aprilgrid": len(b) // 3}[kind]
    assert len(det) >= least
    # measured: median <= 0.026 px (pinhole), <= 0.06 px (fisheyes); largest 0.27 px
    assert np.median(e) < (0.05 if cam is PIN else 0.12)
    assert e.max() < 0.5


def test_chessboard_ids_follow_opencv_sb_order():
    """findChessboardCornersSB lists the corners of a board of an odd and an even side (the drawn board,
    upright or turned by 180 degrees) in the ids' order: its order follows the squares' colours, and so do
    the ids.  A board of two odd or two even sides looks the same turned by 180 degrees: detect() then
    numbers it as it appears upright (first row running rightwards in the image)."""
    import cv2

    for b in (Board.chessboard(9, 6, 0.04), Board.chessboard(6, 9, 0.04)):
        for roll in (0.0, 180.0):
            R, t = board_pose(b, 3, 0.75, roll_deg=roll)
            img, truth = render_board(b, PIN, R, t)
            ok, sb = cv2.findChessboardCornersSB(img, (b.cols, b.rows), flags=cv2.CALIB_CB_NORMALIZE_IMAGE)
            assert ok
            np.testing.assert_allclose(sb.reshape(-1, 2), truth.image_points, atol=0.5)
            assert np.median(_errors(b.detect(img), truth)) < 0.05
    sym = Board.chessboard(8, 6, 0.04)
    R, t = board_pose(sym, 3, 0.75, roll_deg=180.0)
    img, truth = render_board(sym, PIN, R, t)
    d = sym.detect(img)
    np.testing.assert_allclose(d.image_points, truth.image_points[::-1], atol=0.1)


def test_charuco_and_aprilgrid_partial_boards():
    for kind in ("charuco", "aprilgrid"):
        b = BOARDS[kind]
        R, t = board_pose(b, 0, 0.45, roll_deg=5)
        R, t = R, t + np.array([0.13, 0.0, 0.0])  # the right part of the board leaves the image
        img, truth = render_board(b, PIN, R, t)
        assert 0 < len(truth) < len(b)
        det = b.detect(img)
        assert len(det) >= len(truth) // 2
        assert np.median(_errors(det, truth)) < 0.05


@pytest.mark.parametrize("kind", ["charuco", "aprilgrid"])
def test_off_axis_in_a_fisheye_with_a_nominal_camera(kind):
    """Boards 60-95 degrees off-axis in a 238 degree fisheye: with a nominal camera (a guess: focal 7 %
    off, centre 3 px off, no distortion) the rectified views find more AprilGrid corners and never fewer
    of either board, at the same accuracy."""
    nominal = camgeo.KannalaBrandt(640, 480, fx=150, fy=150, cx=323, cy=237)
    b = BOARDS[kind]
    rng = np.random.default_rng(7)
    plain = views = 0
    for off_axis in (60, 80, 95):
        R, t = random_board_pose(b, off_axis, 0.3, rng, max_tilt_deg=25, max_roll_deg=20)
        img, truth = render_board(b, KB, R, t, blur_px=0.5, noise=1.0, rng=1)
        d0, d1 = b.detect(img), b.detect(img, camera=nominal)
        assert len(d1) >= len(d0)
        plain, views = plain + len(d0), views + len(d1)
        for d in (d0, d1):
            if d.found:
                e = _errors(d, truth)
                assert np.median(e) < 0.15 and e.max() < 1.0
    if kind == "aprilgrid":  # measured: 75 -> 98 corners over these three poses (bench_boards.py --off-axis:
        assert views >= 1.2 * plain  # 48 -> 132 at 80 degrees, 51 -> 99 at 95 over three poses each)
    else:
        assert views > 0


def test_chessboard_95_degrees_off_axis():
    """OpenCV's SB detector finds a whole chessboard 95 degrees off-axis in the fisheye photo itself (when
    its outer squares are in the image too); with a nominal camera the result is the same."""
    b = BOARDS["chessboard"]
    R, t = board_pose(b, 95, 0.4, azimuth_deg=200, tilt_deg=15, roll_deg=5)
    img, truth = render_board(b, KB, R, t, blur_px=0.5, noise=1.0, rng=2)
    assert len(truth) == len(b)
    d0 = b.detect(img)
    d1 = b.detect(img, camera=camgeo.KannalaBrandt(640, 480, fx=150, fy=150, cx=323, cy=237))
    assert len(d0) == len(d1) == len(b)
    assert np.median(_errors(d1, truth)) < 0.12


def test_noise_and_blur():
    b = BOARDS["charuco"]
    R, t = board_pose(b, 8, 0.7, azimuth_deg=200, tilt_deg=35, tilt_azimuth_deg=20, roll_deg=15)
    img, truth = render_board(b, PIN, R, t, blur_px=1.2, noise=3.0, rng=0)
    e = _errors(b.detect(img), truth)
    assert len(e) == len(b) and np.median(e) < 0.1


def test_no_board_is_not_found():
    rng = np.random.default_rng(0)
    clutter = (rng.random((120, 160)) * 255).astype(np.uint8)
    for b in BOARDS.values():
        for img in (np.full((120, 160), 128, np.uint8), clutter):
            d = b.detect(img)
            assert not d.found and len(d) == 0 and d.image_size == (160, 120)
            assert d.image_points.shape == (0, 2) and d.object_points.shape == (0, 3)
    # another board in the photo is not this board
    other = Board.charuco(6, 4, 0.07, 0.052, "DICT_6X6_250")
    R, t = board_pose(other, 0, 0.8)
    img, _ = render_board(other, PIN, R, t)
    assert not BOARDS["charuco"].detect(img).found and not BOARDS["aprilgrid"].detect(img).found


def test_image_types_give_the_same_corners(tmp_path):
    import cv2

    b = BOARDS["aprilgrid"]
    R, t = board_pose(b, 4, 0.6, tilt_deg=20, roll_deg=8)
    img, _ = render_board(b, PIN, R, t)
    ref = b.detect(img)
    path = tmp_path / "photo.png"
    cv2.imwrite(str(path), img)
    variants = [img.astype(np.uint16) * 257, img.astype(np.float32) / 255.0, img.astype(np.float64) * 4.0,
                np.repeat(img[..., None], 3, axis=2), np.repeat(img[..., None], 4, axis=2), img[..., None], str(path),
                path]
    for v in variants:
        d = b.detect(v)
        np.testing.assert_array_equal(d.ids, ref.ids)
        np.testing.assert_allclose(d.image_points, ref.image_points, atol=0.02)


def test_bad_images_are_named(tmp_path):
    b = BOARDS["chessboard"]
    text = tmp_path / "notes.png"
    text.write_text("not an image")
    with pytest.raises(ValueError, match="notes.png.*not an image"):
        b.detect(text)
    with pytest.raises(FileNotFoundError, match="missing.jpg"):
        b.detect(str(tmp_path / "missing.jpg"))
    with pytest.raises(TypeError, match="image must be uint8, uint16 or float, got dtype int32"):
        b.detect(np.zeros((100, 100), np.int32))
    with pytest.raises(TypeError, match="image must be uint8, uint16 or float, got dtype bool"):
        b.detect(np.zeros((100, 100), bool))
    with pytest.raises(ValueError, match=r"image must have shape .* got \(100, 100, 2\)"):
        b.detect(np.zeros((100, 100, 2), np.uint8))
    with pytest.raises(ValueError, match="too small"):
        b.detect(np.zeros((4, 100), np.uint8))
    with pytest.raises(TypeError, match="image must be a path or a NumPy array"):
        b.detect([[0, 1], [1, 0]])
    with pytest.raises(ValueError, match="non-finite"):
        b.detect(np.full((50, 50), np.nan))
    with pytest.raises(ValueError, match="camera is 640x480 but the image is 100x100"):
        b.detect(np.zeros((100, 100), np.uint8), camera=KB)
    with pytest.raises(TypeError, match="camera must be one camgeo camera"):
        b.detect(np.zeros((100, 100), np.uint8), camera="kb")
    with pytest.raises(ValueError, match="min_corners"):
        b.detect(np.zeros((100, 100), np.uint8), min_corners=0)


# ----------------------------------------------------------------- the renderer
def test_render_truth_and_sides():
    b = Board.chessboard(4, 3, 0.05)
    R, t = board_pose(b, 0, 1.0)
    np.testing.assert_allclose(R, np.eye(3), atol=1e-15)
    img, truth = render_board(b, PIN, R, t, background=77)
    # fronto-parallel at 1 m: corner (c, r) at the closed-form pinhole pixel
    X = b.points + t
    np.testing.assert_allclose(truth.image_points, 420 * X[:, :2] / X[:, 2:] + [239.5, 179.5], atol=1e-9)
    assert img[0, 0] == 77 and img.dtype == np.uint8 and img.shape == (360, 480)
    # paper (white) just outside the pattern, ink on the first square (its outer square at corner 0 is white)
    u0, v0 = truth.image_points[0]
    assert img[int(v0 - 5), int(u0 - 5)] == 230 and img[int(v0 + 5), int(u0 - 5)] == 25
    # seen from the back: background only, no corners
    back, none = render_board(b, PIN, R @ camgeo.rotation_y(math.pi), t, background=77)
    assert (back == 77).all() and not none.found


def test_render_behind_a_fisheye_and_outside_its_circle():
    b = BOARDS["aprilgrid"]
    R, t = board_pose(b, 95, 0.3, azimuth_deg=0)
    img, truth = render_board(b, KB, R, t, outside=3)
    X = b.points[truth.ids] @ R.T + t
    assert truth.found and (X[:, 2] < 0).any()  # corners behind the camera's plane, seen by the fisheye
    circle = camgeo.KannalaBrandt(640, 480, fx=100, fy=100, cx=319.5, cy=239.5)  # valid within ~ r 314 px
    img2, _ = render_board(b, circle, *board_pose(b, 0, 1.0), outside=3)
    assert img2[0, 0] == 3 and img2[240, 320] != 3


def test_poses():
    b = BOARDS["charuco"]
    for off_axis in (0.0, 45.0, 95.0):
        R, t = board_pose(b, off_axis, 0.5, azimuth_deg=60, tilt_deg=20, tilt_azimuth_deg=10, roll_deg=30)
        c = R @ b.center + t
        assert math.isclose(np.linalg.norm(c), 0.5, rel_tol=1e-12)
        assert math.isclose(math.degrees(math.acos(c[2] / 0.5)), off_axis, abs_tol=1e-9)
        normal = R[:, 2]  # the board's z axis (into the board) in the camera frame
        assert math.isclose(math.degrees(math.acos(normal @ c / 0.5)), 20.0, abs_tol=1e-9)
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    a = random_board_pose(b, 80, 0.4, 3)
    assert all(np.array_equal(x, y) for x, y in zip(a, random_board_pose(b, 80, 0.4, 3)))
    with pytest.raises(ValueError, match="tilt_deg"):
        board_pose(b, 10, 0.5, tilt_deg=95)
    with pytest.raises(ValueError, match="distance"):
        board_pose(b, 10, -0.5)
    with pytest.raises(ValueError, match="R must be a proper rotation"):
        render_board(b, PIN, np.diag([1.0, 1.0, -1.0]), [0, 0, 1])
    with pytest.raises(ValueError, match="t must be a finite 3-vector"):
        render_board(b, PIN, np.eye(3), [0, 0])
    with pytest.raises(ValueError, match="background must be"):
        render_board(b, PIN, np.eye(3), [0, 0, 1], background=np.zeros((3, 3)))
