"""Generate docs/images/boards.png: the three boards as Board.draw prints them, and an AprilGrid 80 degrees
off-axis in a 238-degree fisheye, its corners found in the photo alone and with a nominal camera.

Left: ``chessboard:8x5:0.05``, ``charuco:6x4:0.07:0.052`` and ``aprilgrid:4x3:0.07:0.3`` (``Board.draw``),
with corner 0 marked (red) and the board's x (right) and y (down) axes.  Right: a photo rendered by
``camgeo.calib.synthetic.render_board`` through a Kannala-Brandt fisheye (238 degrees horizontally); red:
the corners ``board.detect(photo)`` finds, green: those added by ``board.detect(photo, camera=nominal)``
(a guess of the camera: focal 7 % off, no distortion).

Run:  python docs/scripts/make_boards_figure.py      (a few seconds)
"""

from __future__ import annotations

import os

import numpy as np

import camgeo
from camgeo.calib.board import Board
from camgeo.calib.synthetic import board_pose, render_board

OUT = os.path.join(os.path.dirname(__file__), "..", "images", "boards.png")
PANEL_H = 300


def _printed(board: Board) -> np.ndarray:
    """The drawn board (RGB, PANEL_H tall) with corner 0 and the board axes."""
    import cv2

    pps = 60.0
    img = cv2.cvtColor(board.draw(pps, margin=0.6), cv2.COLOR_GRAY2BGR)
    x0, y0 = board.extent[:2]
    unit = board.params.get("tag_size", board.params.get("square"))
    m = round(0.6 * pps)

    def pix(p: np.ndarray) -> tuple:
        return (int(round((p[0] - x0) / unit * pps + m - 0.5)), int(round((p[1] - y0) / unit * pps + m - 0.5)))

    o = board.points[0]
    cv2.arrowedLine(img, pix(o), pix(o + [0.6 * unit, 0, 0]), (0, 0, 230), 4, cv2.LINE_AA, tipLength=0.3)
    cv2.arrowedLine(img, pix(o), pix(o + [0, 0.6 * unit, 0]), (0, 170, 0), 4, cv2.LINE_AA, tipLength=0.3)
    cv2.circle(img, pix(o), 9, (0, 0, 230), -1, cv2.LINE_AA)
    s = PANEL_H / img.shape[0]
    return cv2.resize(img, (int(round(img.shape[1] * s)), PANEL_H), interpolation=cv2.INTER_AREA)


def _photo() -> np.ndarray:
    import cv2

    kb = camgeo.KannalaBrandt(640, 480, fx=140, fy=140, cx=319.5, cy=239.5, k1=0.03, k2=-0.006, k3=0.001, k4=0.0)
    nominal = camgeo.KannalaBrandt(640, 480, fx=150, fy=150, cx=323, cy=237)
    b = Board.aprilgrid(4, 3, 0.07, 0.3)
    R, t = board_pose(b, 80, 0.3, azimuth_deg=-20, tilt_deg=20, tilt_azimuth_deg=60, roll_deg=10)
    img, _ = render_board(b, kb, R, t, blur_px=0.5, noise=1.0, rng=0)
    plain, views = b.detect(img), b.detect(img, camera=nominal)
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    added = ~np.isin(views.ids, plain.ids)
    for uv, colour in [(plain.image_points, (0, 0, 230)), (views.image_points[added], (0, 200, 0))]:
        for u, v in uv:
            cv2.circle(out, (int(round(u * 4)), int(round(v * 4))), 12, colour, 2, cv2.LINE_AA, shift=2)
    for k, text in enumerate([f"photo alone: {len(plain)} corners (red)",
                              f"with a nominal camera: {len(views)} (+ green)"]):
        cv2.putText(out, text, (290, 410 + 18 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def _fit_width(img: np.ndarray, width: int) -> np.ndarray:
    import cv2

    return cv2.resize(img, (width, int(round(img.shape[0] * width / img.shape[1]))), interpolation=cv2.INTER_AREA)


def main() -> None:
    import cv2

    boards = [Board.chessboard(8, 5, 0.05), Board.charuco(6, 4, 0.07, 0.052), Board.aprilgrid(4, 3, 0.07, 0.3)]
    column = []
    for b in boards:
        column += [_fit_width(_printed(b), 330), np.full((10, 330, 3), 255, np.uint8)]
    left = np.concatenate(column[:-1], axis=0)
    photo = _photo()[40:440, 280:640]  # the part of the fisheye frame that holds the board
    photo = cv2.resize(photo, (int(round(photo.shape[1] * left.shape[0] / photo.shape[0])), left.shape[0]),
                       interpolation=cv2.INTER_CUBIC)
    fig = np.concatenate([left, np.full((left.shape[0], 12, 3), 255, np.uint8), photo], axis=1)
    cv2.imwrite(OUT, fig, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"wrote {os.path.normpath(OUT)} ({fig.shape[1]}x{fig.shape[0]})")


if __name__ == "__main__":
    main()
