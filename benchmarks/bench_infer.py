"""End-to-end prediction on the ScanNet++ Kannala-Brandt camera (1752x1168), each figure beside its reference.

    python benchmarks/bench_infer.py                      # all parts, a few minutes on 2 cores
    python benchmarks/bench_infer.py --only plan e2e      # skip the 1-vs-2-process part
    python benchmarks/bench_infer.py --repeat 7 --threads 2 --frames 8

Parts (one process unless said otherwise, random weights, nothing downloaded):

* ``plan`` -- warm ``DepthAnyCamera.predict`` time outside the network, as a number of
  full-image ``cv2.remap`` calls of that camera (uint8 RGB, 1752x1168, fixed-point map)
  measured in the same run.  Two ways: a stub network that costs nothing (the whole call is
  geometry), and the shipped default model minus its own network time.  Also the cold plan
  build and, for reference, the same prediction with ``plan_cache_size=0`` (maps rebuilt per call).
* ``e2e`` -- the released architecture (``dac_resnet101``: ResNet-101 + IDiscERP) at the
  authors' angular resolution on this camera (forward ERP height 750, ``resolution=500/933``:
  a 360x721 patch): warm predict in fp32 and bf16 autocast, and the bf16 - fp32 depth
  difference on a rendered view.
* ``procs`` -- ``dac predict``-style sequence throughput (predict + 16-bit PNGs + preview video,
  default model) on ``--frames`` frames: one process with ``--threads`` threads against two
  processes under ``torch.distributed.run`` with one thread each.

Timings are medians (and minima) over ``--repeat`` calls after a warm-up.  On a shared
machine, compare ratios measured in the same run rather than absolute times.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Tuple

import numpy as np

EXAMPLES = Path(__file__).resolve().parents[1] / "camgeo" / "examples"


def _times(fn: Callable[[], Any], repeat: int) -> Tuple[float, float]:
    fn()
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return statistics.median(ts), min(ts)


def _camera() -> Any:
    import camgeo

    return camgeo.load_camera(EXAMPLES / "scannetpp_kb.json")


def _image(cam: Any) -> np.ndarray:
    from dac_models.data.render import render_view

    return render_view(cam, seed=0).image


def _remap_reference(cam: Any, image: np.ndarray) -> Callable[[], Any]:
    """One full-image cv2.remap of the camera: the camera into itself turned by 1 degree (fixed-point map)."""
    import camgeo

    w = camgeo.Warper(cam, cam, R=camgeo.rotation_from_pitch_roll(0.0175, 0.0))
    return lambda: w(image)


class _Stub:
    """A network that costs nothing: depth 2 everywhere."""

    def __new__(cls, config: Any) -> Any:
        import torch

        class Stub(torch.nn.Module):
            def __init__(self) -> None:
                super().__init__()
                self.config = config
                self.anchor = torch.nn.Parameter(torch.zeros(()))

            def forward(self, image: Any, lonlat: Any = None, mask: Any = None) -> Any:
                b, _, h, w = image.shape
                return {"depth": torch.full((b, 1, h, w), 2.0)}

        return Stub()


def _network_time(dac: Any, plan: Any, image: np.ndarray, repeat: int) -> Tuple[float, float]:
    x = dac._network_input(plan, image, plan.camera, "")
    return _times(lambda: dac._forward([x], [plan]), repeat)


def part_plan(args: argparse.Namespace) -> List[Dict[str, Any]]:
    import dac_models
    from dac_models.infer import DepthAnyCamera

    cam = _camera()
    img = _image(cam)
    ref = _times(_remap_reference(cam, img), args.repeat)
    rows: List[Dict[str, Any]] = [{"what": "one full-image cv2.remap (1752x1168 RGB uint8)", "median_ms": ref[0] * 1e3,
                                   "min_ms": ref[1] * 1e3, "remaps": 1.0}]
    cfg = dac_models.get_model_config("dac_resnet101")
    stub = DepthAnyCamera(_Stub(cfg), device="cpu", precision="fp32", resolution=500 / 933)
    t0 = time.perf_counter()
    plan = stub.plan(cam)
    cold = time.perf_counter() - t0
    warm = _times(lambda: stub.predict(img, cam), args.repeat)
    rows.append({"what": f"predict, stub network, patch {plan.patch.height}x{plan.patch.width} (all geometry)",
                 "median_ms": warm[0] * 1e3, "min_ms": warm[1] * 1e3, "remaps": warm[0] / ref[0]})
    rows.append({"what": "plan build (cold, once per camera)", "median_ms": cold * 1e3, "min_ms": cold * 1e3,
                 "remaps": cold / ref[0]})
    nocache = DepthAnyCamera(_Stub(cfg), device="cpu", precision="fp32", resolution=500 / 933, plan_cache_size=0)
    nc = _times(lambda: nocache.predict(img, cam), max(1, args.repeat // 3))
    rows.append({"what": "predict, stub network, plan_cache_size=0 (maps rebuilt per call)",
                 "median_ms": nc[0] * 1e3, "min_ms": nc[1] * 1e3, "remaps": nc[0] / ref[0]})
    dac = DepthAnyCamera("default", device="cpu", precision="fp32")
    dplan = dac.plan(cam)
    total = _times(lambda: dac.predict(img, cam), args.repeat)
    net = _network_time(dac, dplan, img, args.repeat)
    rows.append({"what": f"predict, default model (patch {dplan.patch.height}x{dplan.patch.width})",
                 "median_ms": total[0] * 1e3, "min_ms": total[1] * 1e3, "remaps": total[0] / ref[0]})
    rows.append({"what": "  of which the network", "median_ms": net[0] * 1e3, "min_ms": net[1] * 1e3,
                 "remaps": net[0] / ref[0]})
    rows.append({"what": "  outside the network (difference of medians)", "median_ms": (total[0] - net[0]) * 1e3,
                 "min_ms": (total[1] - net[1]) * 1e3, "remaps": (total[0] - net[0]) / ref[0]})
    return rows


def part_e2e(args: argparse.Namespace) -> List[Dict[str, Any]]:
    import torch

    import dac_models
    from dac_models.infer import DepthAnyCamera

    cam = _camera()
    img = _image(cam)
    torch.manual_seed(0)
    net = dac_models.create_model("dac_resnet101").eval()
    rows: List[Dict[str, Any]] = []
    preds = {}
    ref = _times(_remap_reference(cam, img), args.repeat)
    for precision in ("fp32", "bf16"):
        dac = DepthAnyCamera(net, device="cpu", precision=precision, resolution=500 / 933)
        plan = dac.plan(cam)
        t = _times(lambda d=dac: d.predict(img, cam), max(1, args.repeat // 2))
        n = _network_time(dac, plan, img, max(1, args.repeat // 2))
        preds[precision] = dac.predict(img, cam)
        rows.append({"precision": precision, "patch": f"{plan.patch.height}x{plan.patch.width}",
                     "predict_median_s": t[0], "predict_min_s": t[1], "network_median_s": n[0],
                     "outside_network_remaps": (t[0] - n[0]) / ref[0]})
    a, b = preds["fp32"], preds["bf16"]
    both = a.valid & b.valid
    rel = np.abs(b.range[both] - a.range[both]) / a.range[both]
    diff = {"valid_equal": bool(np.array_equal(a.valid, b.valid)), "median_rel": float(np.median(rel)),
            "p99_rel": float(np.percentile(rel, 99)), "max_rel": float(rel.max()),
            "abs_rel_of_bf16_vs_fp32": float(rel.mean())}
    rows.append({"bf16_vs_fp32": diff, "speedup_bf16": rows[0]["predict_median_s"] / rows[1]["predict_median_s"]})
    return rows


def _worker(args: argparse.Namespace) -> None:
    """One process of the ``procs`` part (also run under torch.distributed.run)."""
    import torch

    from dac_models.distributed import barrier, cleanup, current, init_distributed
    from dac_models.infer import DepthAnyCamera
    from dac_models.infer.video import write_sequence
    from dac_models.infer.writers import SequenceWriter

    init_distributed("cpu")
    info = current()
    torch.set_num_threads(args.threads if not info.distributed else 1)
    cam = _camera()
    frames = [np.roll(_image(cam), 17 * i, axis=1) for i in range(args.frames)]
    dac = DepthAnyCamera("default", device="cpu", precision="fp32")
    dac.predict(frames[0], cam)  # warm: plan built, network warmed up
    with tempfile.TemporaryDirectory() as tmp:
        barrier()
        t = time.perf_counter()
        write_sequence(dac, frames, cam, SequenceWriter(Path(tmp) / "seq"), dist=info)
        barrier()
        dt = time.perf_counter() - t
    if info.is_main:
        print(json.dumps({"processes": info.world_size, "frames": args.frames, "seconds": dt,
                          "frames_per_s": args.frames / dt}))
    cleanup()


def part_procs(args: argparse.Namespace) -> List[Dict[str, Any]]:
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    common = [__file__, "--worker", "--frames", str(args.frames), "--threads", str(args.threads)]
    rows = []
    for cmd in ([sys.executable, *common],
                [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2", *common]):
        r = subprocess.run(cmd, env={**env, "OMP_NUM_THREADS": "1" if "torch.distributed.run" in cmd else
                                     str(args.threads)}, capture_output=True, text=True, timeout=1800)
        if r.returncode != 0:
            raise SystemExit(r.stdout[-2000:] + r.stderr[-2000:])
        rows.append(json.loads([ln for ln in r.stdout.splitlines() if ln.startswith("{")][-1]))
    rows[1]["speedup"] = rows[1]["frames_per_s"] / rows[0]["frames_per_s"]
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--only", nargs="+", choices=("plan", "e2e", "procs"), default=("plan", "e2e", "procs"))
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        _worker(args)
        return
    import cv2
    import torch

    torch.set_num_threads(args.threads)
    cv2.setNumThreads(args.threads)
    print(f"torch {torch.__version__}, OpenCV {cv2.__version__}, {args.threads} threads, load average "
          f"{os.getloadavg()[0]:.1f} at start")
    if "plan" in args.only:
        print("\n| what | median ms | min ms | full-image remaps (median) |\n|---|---:|---:|---:|")
        for r in part_plan(args):
            print(f"| {r['what']} | {r['median_ms']:.1f} | {r['min_ms']:.1f} | {r['remaps']:.2f} |")
    if "e2e" in args.only:
        rows = part_e2e(args)
        print("\n| dac_resnet101 | patch | predict median s | min s | network median s | outside network (remaps) |")
        print("|---|---|---:|---:|---:|---:|")
        for r in rows[:2]:
            print(f"| {r['precision']} | {r['patch']} | {r['predict_median_s']:.3f} | {r['predict_min_s']:.3f} | "
                  f"{r['network_median_s']:.3f} | {r['outside_network_remaps']:.2f} |")
        d = rows[2]["bf16_vs_fp32"]
        print(f"\nbf16 speed-up {rows[2]['speedup_bf16']:.2f}x; bf16 vs fp32 range: median rel {d['median_rel']:.2e}, "
              f"p99 {d['p99_rel']:.2e}, max {d['max_rel']:.2e}, mean {d['abs_rel_of_bf16_vs_fp32']:.2e}; "
              f"same valid mask: {d['valid_equal']}")
    if "procs" in args.only:
        rows = part_procs(args)
        print("\n| processes | threads each | frames | seconds | frames/s |\n|---|---:|---:|---:|---:|")
        for r in rows:
            print(f"| {r['processes']} | {args.threads if r['processes'] == 1 else 1} | {r['frames']} | "
                  f"{r['seconds']:.2f} | {r['frames_per_s']:.2f} |")
        print(f"\n2 processes: {rows[1]['speedup']:.2f}x the frames/s of one")
    print(f"\nload average {os.getloadavg()[0]:.1f} at the end")


if __name__ == "__main__":
    main()
