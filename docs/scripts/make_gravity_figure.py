"""Generate docs/images/gravity_fisheye.png: the great circles gravity is estimated from, on a fisheye.

A synthetic Manhattan room (``camgeo.calib._room``, fixed seed) seen by a 190-degree Kannala-Brandt fisheye
pitched up 20 degrees and rolled 5 degrees; ``camgeo.estimate_gravity`` finds its lines and the Manhattan
frame.  Lines are coloured by the vanishing direction they pass through (red: vertical, green and blue: the
two horizontal directions; grey: circles that fit no direction), and the estimated up direction and the
horizon (the great circle perpendicular to it) are drawn through the lens.

Run:  python docs/scripts/make_gravity_figure.py            (a few seconds)
      python docs/scripts/make_gravity_figure.py IMAGE CAMERA.json OUT.png   (any photo and camera file)
"""

from __future__ import annotations

import math
import os
import sys
from typing import Any, Optional

import numpy as np

import camgeo

OUT = os.path.join(os.path.dirname(__file__), "..", "images", "gravity_fisheye.png")
COLOURS = {0: (230, 40, 40), 1: (40, 200, 60), 2: (50, 110, 255)}


def draw(image: np.ndarray, camera: Any, est: Any, all_lines: Optional[Any] = None) -> np.ndarray:
    """An RGB copy of ``image`` (darkened) with the estimate's lines, the horizon and the up direction."""
    import cv2

    rgb = image if image.ndim == 3 else np.repeat(image[..., None], 3, axis=2)
    out = (rgb.astype(np.float64) * 0.55).astype(np.uint8).copy()
    thick = max(1, int(round(max(camera.size) / 400)))
    for ln in all_lines or ():
        cv2.polylines(out, [np.round(ln.pixels).astype(np.int32)], False, (120, 120, 120), thick, cv2.LINE_AA)
    for ln, k in zip(est.lines, est.labels):
        cv2.polylines(out, [np.round(ln.pixels).astype(np.int32)], False, COLOURS[int(k)], thick, cv2.LINE_AA)
    # the horizon: rays perpendicular to up, projected through the lens
    up = est.up
    a = np.cross(up, [0.0, 0.0, 1.0] if abs(up[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    b = np.cross(up, a)
    t = np.linspace(-math.pi, math.pi, 2000)
    uv, ok = camera.project(np.cos(t)[:, None] * a + np.sin(t)[:, None] * b)
    ok = np.asarray(ok) & np.asarray(camera.contains(uv))
    for seg in np.split(np.arange(len(t)), np.flatnonzero(np.diff(ok.astype(int))) + 1):
        if ok[seg[0]] and len(seg) > 1:
            cv2.polylines(out, [np.round(uv[seg]).astype(np.int32)], False, (255, 220, 0), thick, cv2.LINE_AA)
    uv_up, ok_up = camera.project(up)
    if bool(ok_up) and bool(camera.contains(uv_up)):
        cv2.circle(out, tuple(int(x) for x in np.round(uv_up)), 6 * thick, (255, 220, 0), -1, cv2.LINE_AA)
    text = f"pitch {est.pitch_deg:+.2f} deg  roll {est.roll_deg:+.2f} deg  confidence {est.confidence:.2f}"
    cv2.putText(out, text, (8, 8 + 14 * thick), cv2.FONT_HERSHEY_SIMPLEX, 0.45 * thick, (255, 255, 255), thick,
                cv2.LINE_AA)
    return out


def main() -> None:
    import cv2

    from camgeo.calib._room import render_room_scene
    from camgeo.calib.gravity import _lines_of, estimate_gravity

    if len(sys.argv) == 4:
        image = cv2.imread(sys.argv[1], cv2.IMREAD_COLOR)[..., ::-1]
        camera = camgeo.load_camera(sys.argv[2])
        out_path = sys.argv[3]
    else:
        f = 320 / (95 * math.pi / 180)
        camera = camgeo.KannalaBrandt(640, 640, fx=f, fy=f, cx=319.5, cy=319.5, k1=0.01, k2=-0.002, k3=0.0, k4=0.0)
        scene = render_room_scene(camera, pitch=math.radians(20), roll=math.radians(5), yaw=0.5, seed=21,
                                  max_angle=math.radians(95), color=True)
        image, out_path = scene.image, OUT
        print(f"true pitch 20.00 roll 5.00; up {np.round(scene.up, 4)}")
    est = estimate_gravity(image, camera)
    grey, valid = camgeo.calib.lines.grey_image(image)
    all_lines = _lines_of(grey, valid, camera, 1024, 20.0, 45.0)
    print(f"pitch {est.pitch_deg:.2f} roll {est.roll_deg:.2f} conf {est.confidence:.2f} {est.method} "
          f"{est.inliers}/{est.candidates} lines")
    cv2.imwrite(out_path, draw(image, camera, est, all_lines)[..., ::-1])
    print(f"wrote {out_path}")


if __name__ == "__main__":
    main()
