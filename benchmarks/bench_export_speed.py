"""Warm speed of the exported graph against PyTorch, each runtime alone in its own process.

``bench_export.py`` times every runtime in one process, one after the other; there PyTorch's OpenMP
pool and onnxruntime's / OpenVINO's thread pools live side by side, and on a small machine the idle
ones' spinning shows up in the next one's times.  Here every (runtime, threads) cell is a fresh
Python process that builds one predictor, warms it up, times ``--repeats`` calls and exits; cells are
run in ``--rounds`` rounds (a slow moment of the machine hits one round, not a whole column) and the
ratio to the faster PyTorch fp32 predictor of the *same round* is reported (median over rounds).

Runtimes: PyTorch fp32 (``sampler="cv2"``, the CPU default, and ``"torch"``, what the graph holds),
onnxruntime and OpenVINO on the same graph written both ways (``export_onnx(sampling=
"grid_sample")``, the default, and ``"gather"``).  Image: ``skimage.data.astronaut`` (512x512, a
60 degree pinhole; rendered NYU views without scikit-image, as ``bench_export.py``).

    python benchmarks/bench_export_speed.py                                  # default model, 1 and 2 threads
    python benchmarks/bench_export_speed.py --models default dac_resnet101 --rounds 2

``dac_resnet101`` (any name but ``default``) has seeded random weights (the released ones are a
download): its speed is the released model's.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any, Callable, Dict, List

import numpy as np

HERE = Path(__file__).resolve().parent
MODES = ("torch_cv2", "torch_torch", "onnxruntime_grid_sample", "onnxruntime_gather",
         "openvino_grid_sample", "openvino_gather")
LABELS = {"torch_cv2": "PyTorch fp32, sampler cv2", "torch_torch": "PyTorch fp32, sampler torch",
          "onnxruntime_grid_sample": "onnxruntime, sampling grid_sample (default)",
          "onnxruntime_gather": "onnxruntime, sampling gather",
          "openvino_grid_sample": "OpenVINO, sampling grid_sample (default)", "openvino_gather": "OpenVINO, sampling gather"}


def prepare(models: List[str], work: Path) -> str:
    """The photo, its camera, each model's weights and both graphs in ``work``; returns the image's name."""
    import torch

    sys.path.insert(0, str(HERE))
    from bench_export import _source, load_images

    from dac_models.export import export_onnx
    from dac_models.infer import DepthAnyCamera

    _, images = load_images()
    name, img, cam = images[0]
    np.save(work / "image.npy", img)
    (work / "camera.json").write_text(json.dumps(cam.to_dict()))
    for model in models:
        ref = DepthAnyCamera(_source(model), device="cpu", precision="fp32", sampler="torch")
        if model != "default":
            torch.save(ref.model.state_dict(), work / f"{model}.pt")
        for sampling in ("grid_sample", "gather"):
            export_onnx(ref, cam, work / f"{model}_{sampling}.onnx", sampling=sampling)
        print(f"bench_export_speed: exported {model}", file=sys.stderr, flush=True)
    return f"{name} {cam.width}x{cam.height}"


def child(mode: str, threads: int, model: str, repeats: int, work: Path) -> Dict[str, Any]:
    """One cell, in this process: build the predictor, warm up, time ``repeats`` calls."""
    sys.path.insert(0, str(HERE))
    img = np.load(work / "image.npy")
    fn: Callable[[], Any]
    if mode.startswith("torch"):
        import torch

        import camgeo
        from dac_models.infer import DepthAnyCamera

        torch.set_num_threads(threads)
        from bench_export import _source

        cam = camgeo.camera_from_dict(json.loads((work / "camera.json").read_text()))
        src = _source(model)
        if model != "default":
            src.load_state_dict(torch.load(work / f"{model}.pt"))
        dac = DepthAnyCamera(src, device="cpu", precision="fp32", sampler=mode.split("_", 1)[1])
        fn = lambda: dac.predict(img, cam)  # noqa: E731
    else:
        from dac_models.export import OnnxPredictor, OpenVinoPredictor

        runtime, sampling = mode.split("_", 1)
        cls = OnnxPredictor if runtime == "onnxruntime" else OpenVinoPredictor
        run = cls(work / f"{model}_{sampling}.onnx", threads=threads)
        fn = lambda: run.predict(img)  # noqa: E731
    from bench_export import _timed  # warm-up, then the median of ``repeats`` calls

    return {"ms": _timed(fn, repeats) * 1e3, "load": os.getloadavg()[0]}


def table(cells: List[Dict[str, Any]], model: str, threads: int) -> str:
    """Markdown rows for one model and thread count: median ms over rounds, median ratio to PyTorch."""
    rows = [c for c in cells if c["model"] == model and c["threads"] == threads]
    ratios: Dict[str, List[float]] = {m: [] for m in MODES}
    for rnd in sorted({c["round"] for c in rows}):
        this = {c["mode"]: c["ms"] for c in rows if c["round"] == rnd}
        torch_ms = min(this.get("torch_cv2", np.inf), this.get("torch_torch", np.inf))
        for m, ms in this.items():
            ratios[m].append(ms / torch_ms)
    out = [f"| runtime ({model}, {threads} thread{'s' if threads > 1 else ''}) | ms per round | × PyTorch |",
           "|---|---:|---:|"]
    for m in MODES:
        ms = [round(c["ms"]) for c in rows if c["mode"] == m]
        if ms:
            out.append(f"| {LABELS[m]} | {' / '.join(map(str, ms))} | {statistics.median(ratios[m]):.2f} |")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="+", default=["default"])
    ap.add_argument("--threads", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=None, help="timed calls per cell (default 20; 3 for big models)")
    ap.add_argument("--json", default=None, help="also write every cell here")
    ap.add_argument("--child", nargs=5, metavar=("MODE", "THREADS", "MODEL", "REPEATS", "WORK"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        mode, threads, model, repeats, work = args.child
        print(json.dumps(child(mode, int(threads), model, int(repeats), Path(work))))
        return 0
    with tempfile.TemporaryDirectory() as d:
        work = Path(d)
        image = prepare(args.models, work)
        load0 = os.getloadavg()[0]
        cells = []
        for rnd in range(args.rounds):
            for model in args.models:
                repeats = args.repeats or (20 if model == "default" else 3)
                for threads in args.threads:
                    for mode in MODES:
                        cmd = [sys.executable, __file__, "--child", mode, str(threads), model, str(repeats), d]
                        res = subprocess.run(cmd, capture_output=True, text=True)
                        if res.returncode != 0:
                            print(f"bench_export_speed: {mode} failed: {res.stderr.strip()[-300:]}", file=sys.stderr)
                            continue
                        cell = {"round": rnd, "model": model, "threads": threads, "mode": mode,
                                **json.loads(res.stdout.strip().splitlines()[-1])}
                        print(f"bench_export_speed: {json.dumps(cell)}", file=sys.stderr, flush=True)
                        cells.append(cell)
    loads = [c["load"] for c in cells]
    print(f"image {image}; {os.cpu_count()} CPUs; load average {load0:.2f} before, {min(loads):.2f}-{max(loads):.2f} "
          "during; ratio = this runtime / the faster PyTorch fp32 predictor of the same round (median over rounds)\n")
    for model in args.models:
        for threads in args.threads:
            print(table(cells, model, threads) + "\n")
    if args.json:
        Path(args.json).write_text(json.dumps({"image": image, "cells": cells}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
