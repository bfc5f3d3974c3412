"""ONNX export: parity and speed of the exported fixed-camera graph against the warm PyTorch fp32 predictor.

For each model: export for one camera, then on rendered views (dac_models.data.render; the repository
holds no photos) compare the onnxruntime range with ``DepthAnyCamera.predict`` (fp32) -- both with
``sampler="torch"`` (what the graph holds) and with the CPU default ``sampler="cv2"`` -- and time both
warm (median of ``--repeats`` calls after one warm-up), side by side in one run.

    python benchmarks/bench_export.py                                  # default model, NYU 640x480
    python benchmarks/bench_export.py --models default dac_resnet101 --repeats 3

``dac_resnet101`` is built with seeded random weights (the released ones are a download): its speed is
the released model's, its parity a property of the graph, not of trained weights.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Dict, List

import numpy as np


def _timed(fn: Callable[[], Any], repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def _parity(rng: np.ndarray, valid: np.ndarray, ref: Any) -> Dict[str, float]:
    v = ref.valid
    rel = np.abs(rng[v] - ref.range[v]) / ref.range[v]
    return {"median_rel": float(np.median(rel)), "p99_rel": float(np.percentile(rel, 99)),
            "valid_equal": float((valid == v).mean())}


def _source(name: str) -> Any:
    if name == "default":
        return "default"
    import torch

    import dac_models

    torch.manual_seed(0)
    return dac_models.create_model(name).eval()


def bench_model(name: str, camera: Any, images: List[np.ndarray], repeats: int, threads: int) -> Dict[str, Any]:
    import dac_models
    from dac_models.export import OnnxPredictor
    from dac_models.infer import DepthAnyCamera

    src = _source(name)
    ref = DepthAnyCamera(src, device="cpu", precision="fp32", sampler="torch")
    cv2_pred = DepthAnyCamera(ref.model, config=ref.config, device="cpu", precision="fp32", sampler="cv2")
    # PyTorch first: a live onnxruntime session's idle threads spin and would steal the 2 cores from torch
    t_torch = _timed(lambda: ref.predict(images[0], camera), repeats)
    t_cv2 = _timed(lambda: cv2_pred.predict(images[0], camera), repeats)
    with tempfile.TemporaryDirectory() as tmp:
        t = time.perf_counter()
        path = dac_models.export_onnx(ref, camera, Path(tmp) / "m.onnx")
        export_s = time.perf_counter() - t
        size_mb = path.stat().st_size / 2**20
        ort = OnnxPredictor(path, threads=threads)
        rows = []
        for img in images:
            out = ort.predict(img)
            rows.append({"torch_sampler": _parity(out.range, out.valid, ref.predict(img, camera)),
                         "cv2_sampler": _parity(out.range, out.valid, cv2_pred.predict(img, camera))})
        t_ort = _timed(lambda: ort.predict(images[0]), repeats)
    worst = {k: {m: (max if m != "valid_equal" else min)(r[k][m] for r in rows) for m in rows[0][k]}
             for k in rows[0]}
    plan = ref.plan(camera)
    return {"model": name, "patch": [plan.patch.height, plan.patch.width], "export_s": round(export_s, 1),
            "onnx_mb": round(size_mb, 1), "parity_worst_over_images": worst,
            "ms": {"onnxruntime": round(t_ort * 1e3, 1), "torch_fp32_sampler_torch": round(t_torch * 1e3, 1),
                   "torch_fp32_sampler_cv2": round(t_cv2 * 1e3, 1)},
            "ratio_ort_over_torch": round(t_ort / min(t_torch, t_cv2), 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--models", nargs="+", default=["default"])
    ap.add_argument("--camera", default="nyu_pinhole", help="a camgeo example camera (default nyu_pinhole, 640x480)")
    ap.add_argument("--images", type=int, default=2, help="rendered views compared")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2, help="torch and onnxruntime intra-op threads")
    args = ap.parse_args()
    import torch

    import camgeo
    from camgeo.examples import load_example
    from dac_models.data.render import render_view

    torch.set_num_threads(args.threads)
    camera = load_example(args.camera)
    images = [render_view(camera, seed=s).image for s in range(args.images)]
    images = [np.asarray(im, dtype=np.uint8) for im in images]  # render_view gives uint8 RGB
    report = {"camera": f"{args.camera} {camera.width}x{camera.height}", "cpu": os.cpu_count(),
              "threads": args.threads, "loadavg_before": Path("/proc/loadavg").read_text().split()[:3],
              "torch": torch.__version__, "camgeo": getattr(camgeo, "__version__", "?"),
              "results": [bench_model(m, camera, images, args.repeats, args.threads) for m in args.models]}
    report["loadavg_after"] = Path("/proc/loadavg").read_text().split()[:3]
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
