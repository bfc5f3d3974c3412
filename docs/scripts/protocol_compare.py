"""Both protocols on the same predictions (docs/dac/evaluation.md, "The two protocols on one model").

Renders synthetic indoor views (``dac_models.data.render``, level cameras) through an NYUv2
pinhole and a ScanNet++-like Kannala-Brandt fisheye, writes them in the published NYU and
ScanNet++ layouts, and runs ``dac eval`` on them with the shipped default model under
``--protocol dac`` and ``--protocol camgeo``.

    python docs/scripts/protocol_compare.py --out /tmp/protocol_compare [--views 6]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

import camgeo
from dac_models.data.io import write_png16, write_rgb
from dac_models.data.render import render_view
from dac_models.data.testsets import NYU_INTRINSICS
from dac_models.evaluate import main as dac_eval

KB = dict(fx=790.0, fy=791.0, cx=876.0, cy=582.7, k1=-0.03, k2=-0.005, k3=-0.002, k4=0.0001)


def _z_mm(sample) -> np.ndarray:
    rays, ok = sample.camera.rays()
    z = np.where(sample.valid & np.asarray(ok), sample.depth * np.asarray(rays)[..., 2], 0.0)
    return np.clip(np.rint(z * 1000), 0, 65535).astype(np.uint16)


def write_nyu(root: Path, n: int) -> None:
    fx, fy, cx, cy = NYU_INTRINSICS
    cam = camgeo.Pinhole(width=640, height=480, fx=fx, fy=fy, cx=cx, cy=cy)
    for k in range(n):
        s = render_view(cam, 1000 + k, max_pitch=0.0, max_roll=0.0).sample
        write_rgb(root / "scene" / f"rgb_{k:05d}.jpg", s.image)
        write_png16(root / "scene" / f"sync_depth_{k:05d}.png", _z_mm(s))


def write_scannetpp(root: Path, n: int) -> None:
    cam = camgeo.KannalaBrandt(width=1752, height=1168, **KB)
    dslr = root / "data" / "synthetic" / "dslr"
    level = np.array([[1.0, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 1.5], [0, 0, 0, 1]])  # GL camera looking along +y
    frames = []
    for k in range(n):
        s = render_view(cam, 2000 + k, max_pitch=0.0, max_roll=0.0).sample
        write_rgb(dslr / "resized_images" / f"DSC{k:05d}.JPG", s.image)
        write_png16(dslr / "render_depth" / f"DSC{k:05d}.png", _z_mm(s))
        frames.append({"file_path": f"DSC{k:05d}.JPG", "transform_matrix": level.tolist()})
    tf = {"camera_model": "OPENCV_FISHEYE", "fl_x": KB["fx"], "fl_y": KB["fy"], "cx": KB["cx"] + 0.5,
          "cy": KB["cy"] + 0.5, **{f"k{i}": KB[f"k{i}"] for i in range(1, 5)}, "w": 1752, "h": 1168,
          "frames": frames, "test_frames": []}
    (dslr / "nerfstudio").mkdir(parents=True, exist_ok=True)
    (dslr / "nerfstudio" / "transforms.json").write_text(json.dumps(tf), encoding="utf-8")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="/tmp/protocol_compare")
    ap.add_argument("--views", type=int, default=6)
    args = ap.parse_args()
    out = Path(args.out)
    write_nyu(out / "nyu", args.views)
    write_scannetpp(out / "scannetpp", max(1, args.views // 2))
    sets = ["--dataset", f"nyu={out / 'nyu'}", "--dataset", f"scannetpp={out / 'scannetpp'}"]
    for proto in ("dac", "camgeo"):
        assert dac_eval(["--weights", "default", "--protocol", proto, *sets, "--method", f"default model, {proto}",
                         "--device", "cpu", "--out", str(out / proto), "--formats", "json"]) == 0
    assert dac_eval(["--reports", str(out / "dac" / "results.json"), str(out / "camgeo" / "results.json"),
                     "--metrics", "d1,abs_rel,rmse", "--out", str(out / "both"), "--formats", "md"]) == 0
    print((out / "both" / "results.md").read_text(encoding="utf-8"))


if __name__ == "__main__":
    main()
