"""Streaming a long recording (issue 27 item 3): memory stays flat and frames/s is steady.

Writes a synthetic ROS 2 bag (sqlite3 by default) of ``--frames`` small images (``--size``,
rgb8, 10 Hz, a CameraInfo per image), then runs ``predict_recording`` over it with a tiny
untrained model (``dac_tiny``, random weights: the speed and memory of the pipeline, not of a
real network) into a new bag, sampling the process's resident memory (RSS) after the first
frame, at the middle and at the end, and the frames/s over each half.  The claim: RSS at the
middle and the end within +-50 MB of the start.

Run:  python benchmarks/bench_recording.py                          (10 000 frames: minutes on 2 cores)
      python benchmarks/bench_recording.py --frames 1000 --points --out-format mcap
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, List

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def rss_mb() -> float:
    """Resident memory of this process, MB (``/proc/self/statm``; psutil elsewhere)."""
    try:
        pages = int(Path("/proc/self/statm").read_text().split()[1])
        return pages * os.sysconf("SC_PAGE_SIZE") / 1e6
    except (OSError, ValueError, IndexError):
        import psutil

        return psutil.Process().memory_info().rss / 1e6


def write_bag(path: Path, frames: int, w: int, h: int, storage: str) -> None:
    """A bag of ``frames`` rgb8 images on /cam0/image_raw (a moving gradient) and CameraInfo on /cam0/camera_info."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    T = ts.types
    y, x = np.mgrid[0:h, 0:w]
    f = 0.9 * w
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=8, storage_plugin=plugin) as wr:
        ci = wr.add_connection("/cam0/image_raw", "sensor_msgs/msg/Image", typestore=ts)
        cc = wr.add_connection("/cam0/camera_info", "sensor_msgs/msg/CameraInfo", typestore=ts)
        for i in range(frames):
            t = 1_700_000_000_000_000_000 + i * 100_000_000
            hdr = T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=t // 10**9, nanosec=t % 10**9),
                                           frame_id="cam0")
            rgb = np.stack([(x * 4 + i) % 256, (y * 5) % 256, np.full_like(x, i % 256)], -1).astype(np.uint8)
            img = T["sensor_msgs/msg/Image"](header=hdr, height=h, width=w, encoding="rgb8", is_bigendian=0,
                                             step=3 * w, data=rgb.reshape(-1))
            info = T["sensor_msgs/msg/CameraInfo"](
                header=hdr, height=h, width=w, distortion_model="plumb_bob", d=np.array([0.01, 0, 0, 0, 0.0]),
                k=np.array([f, 0, (w - 1) / 2, 0, f, (h - 1) / 2, 0, 0, 1.0]), r=np.eye(3).reshape(-1),
                p=np.array([f, 0, (w - 1) / 2, 0, 0, f, (h - 1) / 2, 0, 0, 0, 1, 0.0]), binning_x=0, binning_y=0,
                roi=roi)
            wr.write(cc, t, ts.serialize_cdr(info, "sensor_msgs/msg/CameraInfo"))
            wr.write(ci, t + 1, ts.serialize_cdr(img, "sensor_msgs/msg/Image"))


def main(argv: Any = None) -> Dict[str, Any]:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--frames", type=int, default=10_000)
    ap.add_argument("--size", default="64x48", help="WxH of the images")
    ap.add_argument("--storage", choices=("sqlite3", "mcap"), default="sqlite3", help="the input bag's storage")
    ap.add_argument("--out-format", choices=("ros2", "mcap", "files"), default="ros2")
    ap.add_argument("--points", action="store_true", help="also write point clouds")
    ap.add_argument("--threads", type=int, default=1, help="torch threads")
    ap.add_argument("--keep", default=None, help="write the bags here instead of a temporary folder")
    args = ap.parse_args(argv)
    import torch

    from dac_models.factory import create_model
    from dac_models.infer import DepthAnyCamera
    from dac_models.infer.recording import predict_recording

    torch.set_num_threads(args.threads)
    w, h = (int(v) for v in args.size.lower().split("x"))
    tmp = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_recording_"))
    try:
        t0 = time.perf_counter()
        src = tmp / "in"
        write_bag(src, args.frames, w, h, args.storage)
        t_write = time.perf_counter() - t0
        torch.manual_seed(0)
        dac = DepthAnyCamera(create_model("dac_tiny"), device="cpu", precision="fp32")
        marks = {1: "start", args.frames // 2: "middle", args.frames: "end"}
        samples: List[Dict[str, Any]] = []
        count = [0]

        def sample(pred: Any, frame: Any) -> None:
            count[0] += 1
            if count[0] in marks:
                samples.append({"at": marks[count[0]], "frame": count[0], "rss_mb": round(rss_mb(), 1),
                                "t": time.perf_counter()})

        s = predict_recording(dac, src, tmp / "out", image_topic="/cam0/image_raw", out_format=args.out_format,
                              points=args.points, on_frame=sample, progress="bench_recording")
        start, mid, end = samples
        out = {
            "frames": s["frames"], "size": f"{w}x{h}", "input_storage": args.storage, "out_format": args.out_format,
            "points": args.points, "torch_threads": args.threads, "bag_write_s": round(t_write, 1),
            "rss_mb": {k["at"]: k["rss_mb"] for k in samples},
            "rss_drift_mb": {"middle": round(mid["rss_mb"] - start["rss_mb"], 1),
                             "end": round(end["rss_mb"] - start["rss_mb"], 1)},
            "frames_per_s": {"overall": round(s["frames_per_second"], 1),
                             "first_half": round((mid["frame"] - 1) / (mid["t"] - start["t"]), 1),
                             "second_half": round((end["frame"] - mid["frame"]) / (end["t"] - mid["t"]), 1)},
            "input_mb": round(sum(p.stat().st_size for p in src.iterdir()) / 1e6, 1),
            "output_mb": round(sum(p.stat().st_size for p in (tmp / "out").rglob("*") if p.is_file()) / 1e6, 1),
        }
        out["bounded"] = all(abs(v) <= 50 for v in out["rss_drift_mb"].values())
        print(json.dumps(out, indent=2))
        return out
    finally:
        if not args.keep:
            shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
