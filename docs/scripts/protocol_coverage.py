"""Which image pixels the paper's protocol scores (docs/dac/evaluation.md, "What each protocol measures").

Every view of each test set's camera gets a dense ground truth that encodes its pixel index;
``--protocol dac``'s scored pixels are decoded back to the image pixels they came from.

    python docs/scripts/protocol_coverage.py
"""

from __future__ import annotations

import numpy as np

import camgeo
from dac_models.data.sample import Sample
from dac_models.data.testsets import KITTI360_CAMERAS, KITTI_INTRINSICS, NYU_INTRINSICS
from dac_models.evaluate.paper_loader import PAPER_TEST_SETS, paper_input


def cameras():
    fx, fy, cx, cy = NYU_INTRINSICS
    kfx, kfy, kcx, kcy = KITTI_INTRINSICS["2011_09_26"]
    return {
        "matterport3d": camgeo.Equirectangular.full(512),
        "scannetpp": camgeo.KannalaBrandt(width=1752, height=1168, fx=790.0, fy=791.0, cx=876.0, cy=582.7,
                                          k1=-0.03, k2=-0.005, k3=-0.002, k4=0.0001),
        "kitti360": camgeo.Mei(width=1400, height=1400, **KITTI360_CAMERAS["image_02"]),
        "nyu": camgeo.Pinhole(width=640, height=480, fx=fx, fy=fy, cx=cx, cy=cy),
        "kitti": camgeo.Pinhole(width=1242, height=375, fx=kfx, fy=kfy, cx=kcx, cy=kcy),
    }


def main() -> None:
    print("| test set | image | network input | scored network pixels | distinct image pixels behind them |")
    print("|---|---|---|---:|---:|")
    for name, cam in cameras().items():
        h, w = cam.height, cam.width
        depth = (0.02 + np.arange(h * w, dtype=np.float64).reshape(h, w) * 1e-5).astype(np.float32)
        s = Sample(image=np.zeros((h, w, 3), np.uint8), depth=depth, depth_kind="range", valid=np.ones((h, w), bool),
                   camera=cam, dataset=name, depth_cap={"scannetpp": 40.0, "nyu": 10.0}.get(name, 80.0))
        inp = paper_input(s, PAPER_TEST_SETS[name])
        idx = np.rint((inp.gt[inp.mask].astype(np.float64) - 0.02) / 1e-5).astype(np.int64)
        n = int(np.unique(idx).size)
        fh, fw = inp.gt.shape
        print(f"| {name} | {h} × {w} ({h * w:,}) | {fh} × {fw} | {int(inp.mask.sum()):,} | {n:,} |")


if __name__ == "__main__":
    main()
