"""Calibration boards: layouts against OpenCV (chessboard, ChArUco) and Kalibr (AprilGrid), spec strings,
board files (Kalibr target YAML, camgeo JSON / YAML), drawings.

The AprilGrid expectations are written from Kalibr's source, not from camgeo's output:
``GridCalibrationTargetAprilgrid::createGridPoints`` (corner ``r * 2 cols + c`` at
``((c // 2)(1 + s) T + (c % 2) T, (r // 2)(1 + s) T + (r % 2) T)``, ``y`` up the sheet) and
``kalibr_create_target_pdf`` (tag ``n_cols * y + x`` at ``(x (1 + s) T, y (1 + s) T)`` from the bottom-left,
two black border bits, cell ``(i, j)`` of the code matrix black where bit ``6 i + j`` of the code is 0, the
matrix turned by 180 degrees, row 0 at the top; black squares of side ``s T`` at every tag corner).
"""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from conftest import assert_file_error, requires_cv2
from hypothesis import given, settings
from hypothesis import strategies as st

from camgeo.calib.board import Board, Detection, load_board
from camgeo.io import CameraFileError

# three codes of Kalibr's 36h11 table (aslam_cameras_april/src/createTargetPDF.py, AprilTagCodes.t36h11[0:3])
KALIBR_36H11 = (0xD5D628584, 0xD97F18B49, 0xDD280910E)


# ------------------------------------------------------------------ layouts
def test_chessboard_points_row_by_row():
    b = Board.chessboard(9, 6, 0.025)
    assert b.points.shape == (54, 3) and b.points.dtype == np.float64
    # corner r * cols + c at (c * square, r * square, 0)
    np.testing.assert_allclose(b.points[0], [0, 0, 0])
    np.testing.assert_allclose(b.points[1], [0.025, 0, 0])
    np.testing.assert_allclose(b.points[9], [0, 0.025, 0])
    np.testing.assert_allclose(b.points[53], [8 * 0.025, 5 * 0.025, 0])
    r = Board.chessboard(4, 3, 0.02, square_y=0.03)
    np.testing.assert_allclose(r.points[5], [0.02, 0.03, 0])
    assert r.extent == (-0.02, -0.03, 0.08, 0.09)


@requires_cv2
@pytest.mark.parametrize("cols, rows, legacy", [(5, 4, False), (5, 4, True), (7, 5, False), (7, 5, True),
                                                (6, 8, True), (3, 2, False)])
def test_charuco_layout_is_opencvs(cols, rows, legacy):
    import cv2

    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_250)
    ref = cv2.aruco.CharucoBoard((cols, rows), 0.04, 0.03, d)
    ref.setLegacyPattern(legacy)
    b = Board.charuco(cols, rows, 0.04, 0.03, "DICT_4X4_250", legacy=legacy)
    np.testing.assert_allclose(b.points, np.asarray(ref.getChessboardCorners()), atol=1e-12)
    # marker ids and corners: ours from the layout rule, OpenCV's from getIds / getObjPoints
    from camgeo.calib._board_layout import charuco_marker_cells

    cells = charuco_marker_cells(cols, rows, legacy)
    assert np.asarray(ref.getIds()).ravel().tolist() == list(range(len(cells)))
    off = 0.005
    tl = np.stack([cells[:, 1] * 0.04 + off, cells[:, 0] * 0.04 + off], -1)
    obj = np.asarray(ref.getObjPoints())  # (n, 4, 3): tl, tr, br, bl
    np.testing.assert_allclose(obj[:, 0, :2], tl, atol=1e-12)
    np.testing.assert_allclose(obj[:, 2, :2], tl + 0.03, atol=1e-12)


@requires_cv2
@pytest.mark.parametrize("legacy", [False, True])
def test_charuco_paint_matches_opencv_generate_image(legacy):
    """camgeo's own painting of a ChArUco board (used to render photos) is OpenCV's print, pixel for pixel."""
    import cv2

    from camgeo.calib import _board_layout as lay
    from camgeo.calib._board_draw import raster_geometry

    b = Board.charuco(6, 4, 0.04, 0.028, "DICT_5X5_100", legacy=legacy)  # 7 cells of 4 mm per marker
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_5X5_100)
    ref = cv2.aruco.CharucoBoard((6, 4), 0.04, 0.028, d)
    ref.setLegacyPattern(legacy)
    x0, y0, step, m, w, h = raster_geometry("charuco", b.params, 100.0, 0.2)  # every edge on a pixel edge
    opencv = ref.generateImage((w, h), marginSize=m, borderBits=1)
    ours = lay.supersampled("charuco", b.params, x0, y0, step, (h, w), 1)
    assert np.array_equal(opencv > 127, ours > 0.5)
    assert np.array_equal(b.draw(100, margin=0.2), opencv)


def _kalibr_point(r: int, c: int, tag: float, s: float) -> tuple:
    """Kalibr's createGridPoints, in Kalibr's frame (y up the printed sheet)."""
    return ((c // 2) * (1 + s) * tag + (c % 2) * tag, (r // 2) * (1 + s) * tag + (r % 2) * tag)


def test_aprilgrid_points_are_kalibrs_with_y_down():
    cols, rows, tag, s = 6, 4, 0.088, 0.3
    b = Board.aprilgrid(cols, rows, tag, s)
    assert len(b) == 4 * cols * rows
    for r in range(2 * rows):
        for c in range(2 * cols):
            x, y = _kalibr_point(r, c, tag, s)
            np.testing.assert_allclose(b.points[r * 2 * cols + c], [x, -y, 0.0], atol=1e-15)
    # Kalibr's 2x2 diagram: 0-1 | 2-3 along the bottom, 4-5 | 6-7 the top of tags 0 and 1, 8 the bottom-left
    # corner of tag 2 (above tag 0)
    g = Board.aprilgrid(2, 2, 1.0, 0.5)
    np.testing.assert_allclose(g.points[[1, 2, 5, 8, 15], :2], [[1, 0], [1.5, 0], [1, -1], [0, -1.5], [2.5, -2.5]])


def _kalibr_tag_cells(code: int) -> np.ndarray:
    """The printed tag (10 x 10 cells, row 0 at the top, True = white) by kalibr_create_target_pdf."""
    m = np.zeros((6, 6), bool)
    for i in range(6):
        for j in range(6):
            m[i, j] = bool(code & (1 << (6 * i + j)))  # codeMatrix[i, j] = 1 (black) where the bit is 0
    cells = np.zeros((10, 10), bool)
    cells[2:8, 2:8] = np.rot90(m, 2)
    return cells


@requires_cv2
def test_aprilgrid_tags_are_kalibrs_print():
    from camgeo.calib import _board_layout as lay

    cols, rows, tag, s = 3, 2, 1.0, 0.3
    b = Board.aprilgrid(cols, rows, tag, s)
    k = np.arange(10) + 0.5
    for tid, code in enumerate(KALIBR_36H11):
        tx, ty = tid % cols, tid // cols  # Kalibr: id = n_cols * y + x, y counted from the bottom
        left, bottom = tx * (1 + s) * tag, ty * (1 + s) * tag  # Kalibr's frame
        xx = left + k[None, :] / 10 * tag
        yy = -(bottom + tag - k[:, None] / 10 * tag)  # row 0 at the top; camgeo's y = -Kalibr's y
        seen = lay.paint("aprilgrid", b.params, *np.broadcast_arrays(xx, yy)) > 0.5
        assert np.array_equal(seen, _kalibr_tag_cells(code)), tid
    # the corner squares: black at every crossing of the gaps, the gaps white beside them
    gap = s * tag
    cx = np.array([-gap / 2, (1 + s) * tag - gap / 2])
    assert (lay.paint("aprilgrid", b.params, cx, -cx) == 0).all()
    assert (lay.paint("aprilgrid", b.params, np.array([tag / 2]), np.array([gap / 2])) == 1).all()


@requires_cv2
def test_draw_sizes_and_chessboard_colours():
    b = Board.chessboard(9, 6, 0.025)
    img = b.draw(40, margin=0.5)
    assert img.dtype == np.uint8 and img.shape == (7 * 40 + 40, 10 * 40 + 40)
    # the outer square at corner 0 (top-left) is white, the next one black
    assert img[20 + 20, 20 + 20] == 255 and img[20 + 20, 20 + 60] == 0 and img[5, 5] == 255
    a = Board.aprilgrid(2, 2, 0.05, 0.3)
    side = round((2 * 1.3 + 0.3) * 250) + 2 * 125  # two tags and three gaps, half a tag of margin each side
    assert a.draw(dpi=127).shape == a.draw(pixels_per_square=250).shape == (side, side)
    assert Board.charuco(5, 4, 0.04, 0.03).draw(50, margin=0).shape == (200, 250)
    with pytest.raises(ValueError, match="pixels_per_square"):
        b.draw(-3)
    with pytest.raises(ValueError, match="not both"):
        b.draw(40, dpi=300)
    with pytest.raises(ValueError, match="margin"):
        b.draw(40, margin=-1)


# ------------------------------------------------------------ value semantics
def test_board_is_immutable_and_compares_by_value():
    b = Board.charuco(5, 7, 0.04, 0.03)
    assert b == Board.parse("charuco:5x7:0.04:0.03:DICT_5X5_100") and hash(b) == hash(Board.charuco(5, 7, 0.04, 0.03))
    assert b != Board.charuco(5, 7, 0.04, 0.03, legacy=True)
    assert pickle.loads(pickle.dumps(b)) == b
    assert eval(repr(b), {"Board": Board}) == b
    with pytest.raises(AttributeError, match="immutable"):
        b.cols = 3  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        b.points[0, 0] = 1.0
    assert b.kind == "charuco" and (b.cols, b.rows) == (5, 7) and len(b) == 24


@pytest.mark.parametrize("spec, kind, n", [
    ("chessboard:9x6:0.025", "chessboard", 54),
    ("checkerboard:6x9:0.03x0.04", "chessboard", 54),
    ("charuco:7x5:0.04:0.03", "charuco", 24),
    ("charuco:7x5:0.04:0.03:DICT_6X6_250:legacy", "charuco", 24),
    ("charuco:7x5:0.04:0.03:4x4_50", "charuco", 24),
    ("aprilgrid:6x6:0.088:0.3", "aprilgrid", 144),
    ("aprilgrid:6x6:0.088:0.3:t36h11", "aprilgrid", 144),
])
def test_spec_strings_round_trip(spec, kind, n):
    b = Board.parse(spec)
    assert b.kind == kind and len(b) == n
    assert Board.parse(b.spec) == b


@pytest.mark.parametrize("spec, match", [
    ("circlegrid:4x11:0.02", "unknown board type 'circlegrid'"),
    ("chessboard:9:0.025", "COLSxROWS"),
    ("chessboard:9x6", "chessboard:COLSxROWS:SQUARE"),
    ("chessboard:9x6:abc", "SQUARE must be a number"),
    ("chessboard:9x6:-0.02", "SQUARE must be a finite positive"),
    ("chessboard:2x6:0.02", "cols must be"),
    ("charuco:5x7:0.04:0.05", "marker .* smaller than square"),
    ("charuco:5x7:0.04:x", "MARKER must be a number"),
    ("charuco:5x7:0.04:0.03:DICT_9X9_1", "dictionary 'DICT_9X9_1'"),
    ("charuco:30x30:0.04:0.03:DICT_4X4_50", "needs 450 markers"),
    ("aprilgrid:6x6:0.088", "aprilgrid:COLSxROWS:TAG:SPACING"),
    ("aprilgrid:6x6:0.088:0.3:16h5", "family must be '36h11'"),
    ("aprilgrid:30x30:0.088:0.3", "587 tags"),
])
def test_spec_errors_name_the_field(spec, match):
    with pytest.raises(ValueError, match=match):
        Board.parse(spec)


def test_constructor_errors_name_the_parameter():
    with pytest.raises(TypeError, match="cols must be an integer"):
        Board.chessboard(9.5, 6, 0.02)
    with pytest.raises(ValueError, match="square must be"):
        Board.chessboard(9, 6, 0.0)
    with pytest.raises(TypeError, match="tag_size must be a positive number"):
        Board.aprilgrid(6, 6, "0.08", 0.3)
    with pytest.raises(TypeError, match="legacy must be True or False"):
        Board.charuco(5, 5, 0.04, 0.03, legacy=1)
    with pytest.raises(TypeError, match="board spec must be a string"):
        Board.parse(42)


# --------------------------------------------------------------------- files
KALIBR_APRILGRID = """target_type: 'aprilgrid' #gridtype
tagCols: 6               #number of apriltags
tagRows: 6               #number of apriltags
tagSize: 0.088           #size of apriltag, edge to edge [m]
tagSpacing: 0.3          #ratio of space between tags to tagSize
"""
KALIBR_CHECKERBOARD = """target_type: 'checkerboard' #gridtype
targetCols: 6               #number of internal chessboard corners
targetRows: 7               #number of internal chessboard corners
rowSpacingMeters: 0.06      #size of one chessboard square [m]
colSpacingMeters: 0.05      #size of one chessboard square [m]
"""


def test_kalibr_target_files(tmp_path):
    p = tmp_path / "april_6x6.yaml"
    p.write_text(KALIBR_APRILGRID)
    assert load_board(p) == Board.aprilgrid(6, 6, 0.088, 0.3)
    q = tmp_path / "checkerboard.yaml"
    q.write_text(KALIBR_CHECKERBOARD)
    b = load_board(str(q))
    # Kalibr: patternSize (targetCols, targetRows), colSpacingMeters along x, rowSpacingMeters along y
    assert b == Board.chessboard(6, 7, 0.05, square_y=0.06)
    for board in (Board.aprilgrid(5, 4, 0.03, 0.25), Board.chessboard(8, 5, 0.04)):
        out = tmp_path / "kalibr_out.yaml"
        board.save(out, format="kalibr")
        assert "target_type" in out.read_text() and load_board(out) == board


@pytest.mark.parametrize("board", [Board.chessboard(9, 6, 0.025, square_y=0.03), Board.charuco(5, 7, 0.04, 0.03),
                                   Board.charuco(6, 6, 0.05, 0.035, "DICT_APRILTAG_36h11", legacy=True),
                                   Board.aprilgrid(6, 6, 0.088, 0.3)])
@pytest.mark.parametrize("ext", [".json", ".yaml"])
def test_own_files_round_trip(tmp_path, board, ext):
    p = tmp_path / f"board{ext}"
    board.save(p)
    assert load_board(p) == board
    assert Board.from_dict(board.to_dict()) == board
    if ext == ".json":
        assert json.loads(p.read_text())["format"] == "camgeo-board"


@pytest.mark.parametrize("text, match", [
    (KALIBR_APRILGRID.replace("tagSize: 0.088 ", ""), r"missing key 'tagSize'"),
    (KALIBR_APRILGRID.replace("0.088", "'big'"), r"\(tagSize\): expected a number"),
    (KALIBR_APRILGRID.replace("tagCols: 6", "tagCols: 2.5"), r"\(tagCols\): expected a positive integer"),
    (KALIBR_APRILGRID.replace("0.3 ", "-0.3 "), "tag_spacing must be a finite positive"),
    ("target_type: 'circlegrid'\ntargetCols: 6\n", "circle grids are not supported"),
    ("target_type: 'dots'\n", r"\(target_type\).*expected aprilgrid or checkerboard"),
    ("- 1\n- 2\n", "expected a mapping"),
    ("cam0:\n  camera_model: pinhole\n", "not a board file.*keys present: cam0"),
    ("tagCols: [6\n", "invalid YAML"),
    ('{"type": "chessboard", "cols": 9, "rows": 6}', r"missing key 'square'"),
    ('{"type": "chessboard", "cols": 9, "rows": 6, "square": 0.02, "colour": 1}', r"board/colour: unknown key"),
    ('{"type": "charuco", "cols": 5, "rows": 7, "square": 0.04, "marker": 0.03, "dictionary": "X"}',
     r"board/dictionary: dictionary 'X'"),
    ('{"type": "hexboard"}', r"board/type: expected one of"),
    ('{"format": "camgeo-board", "version": 7, "type": "chessboard"}', r"board/version"),
    ('{"type": "chessboard", "cols": 9, ', "invalid JSON"),
])
def test_bad_board_files_name_file_and_key(tmp_path, text, match):
    p = tmp_path / "target.yaml"
    assert_file_error(load_board, p, text, match)
    with pytest.raises(CameraFileError, match=str(p).replace("\\", "\\\\")):
        load_board(p)


def test_unreadable_board_files(tmp_path):
    with pytest.raises(CameraFileError, match="no such file|cannot read"):
        load_board(tmp_path / "missing.yaml")
    with pytest.raises(CameraFileError, match="directory"):
        load_board(tmp_path)
    binary = tmp_path / "photo.png"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff\xfe")
    with pytest.raises(CameraFileError, match="not a UTF-8 text file"):
        load_board(binary)
    with pytest.raises(ValueError, match="Kalibr has no ChArUco"):
        Board.charuco(5, 5, 0.04, 0.03).save(tmp_path / "c.yaml", format="kalibr")
    with pytest.raises(ValueError, match="extension"):
        Board.chessboard(5, 4, 0.04).save(tmp_path / "c.txt")


def test_detection_record():
    d = Detection([5, 2, 9], [[5, 5], [2, 2], [9, 9]], np.zeros((3, 3)), (640, 480))
    assert d.ids.tolist() == [2, 5, 9] and d.image_points[:, 0].tolist() == [2, 5, 9]  # sorted by id
    assert d.found and len(d) == 3 and d.image_size == (640, 480)
    with pytest.raises(ValueError, match="read-only"):
        d.image_points[0, 0] = 1
    e = Detection.empty((10, 20))
    assert not e.found and e.image_points.shape == (0, 2) and e.object_points.shape == (0, 3)
    with pytest.raises(ValueError, match="same length"):
        Detection([1, 2], np.zeros((3, 2)), np.zeros((3, 3)), (1, 1))


@settings(max_examples=40)
@given(kind=st.sampled_from(["chessboard", "charuco", "aprilgrid"]), cols=st.integers(3, 12), rows=st.integers(3, 12),
       size=st.floats(1e-3, 2.0), ratio=st.floats(0.05, 0.95), legacy=st.booleans())
def test_spec_and_dict_round_trip_any_board(kind, cols, rows, size, ratio, legacy):
    """Any board survives its spec string and its mapping exactly (lengths printed with repr's round trip)."""
    if kind == "chessboard":
        b = Board.chessboard(cols, rows, size, square_y=size * (0.5 + ratio))
    elif kind == "charuco":
        b = Board.charuco(cols, rows, size, size * ratio, "DICT_6X6_250", legacy=legacy)
    else:
        b = Board.aprilgrid(cols, rows, size, ratio)
    assert Board.parse(b.spec) == b and Board.from_dict(json.loads(json.dumps(b.to_dict()))) == b
    assert np.isfinite(b.points).all() and (b.points[:, 2] == 0).all()
    x0, y0, x1, y1 = b.extent
    assert (b.points[:, 0] > x0).all() and (b.points[:, 0] < x1).all()
    assert (b.points[:, 1] > y0).all() and (b.points[:, 1] < y1).all()
