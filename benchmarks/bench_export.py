"""Deployment runtimes side by side: parity and speed of the exported graph (onnxruntime, OpenVINO, int8)
and of bf16 against the warm PyTorch fp32 predictor, in one run.

For each model, on real photographs (``skimage.data``: astronaut, coffee, chelsea, rocket; each with a
pinhole camera of its size and a 60 degree horizontal FoV) -- or, without scikit-image, on rendered
NYU views (``dac_models.data.render``; a message says so):

* parity: ``DepthAnyCamera(runtime="onnx")`` (one graph per photo's camera, exported on first use)
  against ``DepthAnyCamera.predict`` fp32 with ``sampler="torch"`` (what the graph holds) and with the
  CPU default ``sampler="cv2"``: median / 99th percentile relative range difference, valid masks equal;
* speed on the first photo's camera at the default resolution (``"train"``), warm (median of
  ``--repeats`` calls after one warm-up): PyTorch fp32 (both samplers), PyTorch bf16 autocast,
  onnxruntime fp32, OpenVINO fp32 and bf16 (the graph with ONNX ``GridSample``, the default, and the
  same graph with precomputed bilinear taps: ``export_onnx(sampling="gather")``), onnxruntime int8 (dynamic and static QDQ quantisation of
  Conv / MatMul, static calibrated on the photos) and OpenVINO on the static int8 file, each with its
  accuracy against PyTorch fp32.

    pip install scikit-image          # the photos (not a dependency of the project)
    python benchmarks/bench_export.py                                   # default model
    python benchmarks/bench_export.py --models default dac_resnet101 --repeats 2 --parity-photos-others 1 \
        --others-fp32-only

``dac_resnet101`` (any name but ``default``) is built with seeded random weights (the released ones are
a download): its speed is the released model's, its parity a property of the graph, not of trained
weights.  Runtimes are timed one at a time and released before the next (an idle onnxruntime
session's threads spin and would steal the cores from the next one); ``bench_export_speed.py`` times each
runtime alone in its own process, the numbers to quote for speed.
"""

from __future__ import annotations

import argparse
import gc
import json
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

PHOTOS = ("astronaut", "coffee", "chelsea", "rocket")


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


def _worst(rows: List[Dict[str, float]]) -> Dict[str, float]:
    return {k: (min if k == "valid_equal" else max)(r[k] for r in rows) for k in rows[0]}


def pinhole_for(image: np.ndarray, hfov_deg: float = 60.0) -> Any:
    """A pinhole camera of the image's size: ``hfov_deg`` horizontal FoV, centred principal point."""
    import camgeo

    h, w = image.shape[:2]
    f = (w / 2) / math.tan(math.radians(hfov_deg) / 2)
    return camgeo.Pinhole(width=w, height=h, fx=f, fy=f, cx=(w - 1) / 2, cy=(h - 1) / 2)


def load_images(n_rendered: int = 2) -> Tuple[str, List[Tuple[str, np.ndarray, Any]]]:
    """``(what, [(name, uint8 RGB, camera)])``: the skimage photographs, else rendered NYU views."""
    try:
        from skimage import data
    except ImportError:
        print("bench_export: scikit-image is not installed (pip install scikit-image for the real photos); "
              "falling back to rendered NYU views")
    else:
        out = []
        for name in PHOTOS:
            img = np.ascontiguousarray(getattr(data, name)()[..., :3], dtype=np.uint8)
            out.append((name, img, pinhole_for(img)))
        return "photos (skimage.data)", out
    from camgeo.examples import load_example
    from dac_models.data.render import render_view

    cam = load_example("nyu_pinhole")
    return "rendered NYU views", [(f"render{s}", np.asarray(render_view(cam, seed=s).image, np.uint8), cam)
                                  for s in range(n_rendered)]


def _source(name: str) -> Any:
    if name == "default":
        return "default"
    import torch

    import dac_models

    torch.manual_seed(0)
    return dac_models.create_model(name).eval()


def quantize(src: Path, dst: Path, mode: str, calib: List[np.ndarray]) -> Path:
    """int8 copy of a fixed-camera graph (Conv / MatMul only; the maps and masks stay exact), metadata kept.

    ``mode``: ``"dynamic"`` (weights int8, activations quantised per call) or ``"static"`` (QDQ,
    per-channel weights, activations calibrated on ``calib`` images of the camera's size).
    """
    import onnx
    from onnxruntime.quantization import (
        CalibrationDataReader,
        QuantFormat,
        QuantType,
        quantize_dynamic,
        quantize_static,
    )

    ops = ["Conv", "MatMul"]
    if mode == "dynamic":
        quantize_dynamic(str(src), str(dst), weight_type=QuantType.QUInt8, op_types_to_quantize=ops)
    else:
        class Reader(CalibrationDataReader):
            def __init__(self) -> None:
                self.items = iter([{"image": im} for im in calib])

            def get_next(self) -> Optional[Dict[str, np.ndarray]]:
                return next(self.items, None)

        quantize_static(str(src), str(dst), Reader(), quant_format=QuantFormat.QDQ, op_types_to_quantize=ops,
                        per_channel=True, activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8)
    meta = {p.key: p.value for p in onnx.load(str(src), load_external_data=False).metadata_props}
    proto = onnx.load(str(dst))
    if not any(p.key == "dac.kind" for p in proto.metadata_props):
        for k, v in meta.items():
            e = proto.metadata_props.add()
            e.key, e.value = k, v
        onnx.save(proto, str(dst))
    return dst


def _row(name: str, seconds: float, acc: Optional[Dict[str, float]], **extra: Any) -> Dict[str, Any]:
    row = {"runtime": name, "ms": round(seconds * 1e3, 1), **(acc or {}), **extra}
    print(f"bench_export: {json.dumps(row)}", file=sys.stderr, flush=True)  # progress (stdout: the report)
    return row


def _torch_rows(src: Any, cam: Any, image: np.ndarray, repeats: int,
                fp32_only: bool = False) -> Tuple[Any, Any, List[Dict[str, Any]]]:
    """PyTorch fp32 (torch and cv2 samplers) and bf16 autocast rows; the two fp32 references."""
    from dac_models.infer import DepthAnyCamera

    ref = DepthAnyCamera(src, device="cpu", precision="fp32", sampler="torch")
    cv2_ref = DepthAnyCamera(ref.model, config=ref.config, device="cpu", precision="fp32", sampler="cv2")
    bf16 = DepthAnyCamera(ref.model, config=ref.config, device="cpu", precision="bf16", sampler="cv2")
    base = ref.predict(image, cam)
    rows = [_row("torch fp32, sampler torch (the graph's maps)", _timed(lambda: ref.predict(image, cam), repeats),
                 None),
            _row("torch fp32, sampler cv2 (CPU default)", _timed(lambda: cv2_ref.predict(image, cam), repeats),
                 _parity(cv2_ref.predict(image, cam).range, cv2_ref.predict(image, cam).valid, base))]
    if fp32_only:
        return ref, cv2_ref, rows
    out = bf16.predict(image, cam)
    rows.append(_row("torch bf16 autocast, sampler cv2", _timed(lambda: bf16.predict(image, cam), repeats),
                     _parity(out.range, out.valid, base)))
    return ref, cv2_ref, rows


def _graph_rows(ref: Any, cam: Any, image: np.ndarray, calib: List[np.ndarray], tmp: Path, repeats: int,
                threads: int, fp32_only: bool = False) -> List[Dict[str, Any]]:
    """onnxruntime / OpenVINO fp32, OpenVINO bf16, int8 rows (one runtime alive at a time)."""
    from dac_models.export import OnnxPredictor, OpenVinoPredictor, export_onnx
    from dac_models.infer import DepthAnyCamera

    base = ref.predict(image, cam)

    def measure(name: str, make: Callable[[], Any], predict: Callable[[Any], Any], **extra: Any) -> Dict[str, Any]:
        """Build one runtime, check and time it, let it go (its threads must not spin during the next)."""
        t = time.perf_counter()
        try:
            run = make()
            out = predict(run)
        except Exception as exc:  # a runtime without the kernels for this graph: say so, keep going
            return {"runtime": name, "error": f"{type(exc).__name__}: {str(exc)[:160]}"}
        first = time.perf_counter() - t
        row = _row(name, _timed(lambda: predict(run), repeats), _parity(out.range, out.valid, base),
                   first_call_s=round(first, 1), **extra)
        if hasattr(run, "graphs"):
            row["compiled"] = str(getattr(run.graphs.session(run.plan(cam), run), "precision", "fp32"))
        run = None  # released before the next runtime starts
        gc.collect()
        return row

    def predictor(**kw: Any) -> Callable[[], Any]:
        return lambda: DepthAnyCamera(ref.model, config=ref.config, graph_dir=tmp, threads=threads, **kw)

    rows = [measure("onnxruntime fp32 (DepthAnyCamera runtime='onnx')", predictor(runtime="onnx"),
                    lambda r: r.predict(image, cam))]
    path = next(tmp.glob(f"{cam.model}_{cam.width}x{cam.height}_*.onnx"))
    rows[0]["onnx_mb"] = round(path.stat().st_size / 2**20, 1)
    has_ov = True
    try:
        os.environ.setdefault("OPENVINO_TELEMETRY_OPTOUT", "1")  # as the library does: no usage event
        import openvino  # noqa: F401
    except ImportError:
        has_ov = False
        print("bench_export: openvino not installed: no OpenVINO rows")
    # the same graph with precomputed bilinear taps instead of ONNX GridSample (export_onnx(sampling=...))
    taps = export_onnx(ref, cam, tmp / "gather.onnx", sampling="gather")
    rows.append(measure("onnxruntime fp32, sampling='gather'", lambda: OnnxPredictor(taps, threads=threads),
                        lambda r: r.predict(image), onnx_mb=round(taps.stat().st_size / 2**20, 1)))
    if has_ov:
        rows.append(measure("OpenVINO fp32, sampling='gather'", lambda: OpenVinoPredictor(taps, threads=threads),
                            lambda r: r.predict(image)))
    for prec in (("fp32",) if fp32_only else ("fp32", "bf16")) if has_ov else ():
        rows.append(measure(f"OpenVINO {prec} (runtime='openvino')", predictor(runtime="openvino", precision=prec),
                            lambda r: r.predict(image, cam)))
    for mode in () if fp32_only else ("dynamic", "static"):
        t = time.perf_counter()
        q = quantize(path, tmp / f"int8_{mode}.onnx", mode, calib)
        extra = {"quantize_s": round(time.perf_counter() - t, 1), "onnx_mb": round(q.stat().st_size / 2**20, 1)}
        rows.append(measure(f"onnxruntime int8 {mode}", lambda q=q: OnnxPredictor(q, threads=threads),
                            lambda r: r.predict(image), **extra))
        if mode == "static" and has_ov:
            rows.append(measure("OpenVINO int8 (the static QDQ file)", lambda q=q: OpenVinoPredictor(q, threads=threads),
                                lambda r: r.predict(image)))
    return rows


def _photo_parity(ref: Any, cv2_ref: Any, images: List[Tuple[str, np.ndarray, Any]], tmp: Path,
                  threads: int) -> Dict[str, Any]:
    from dac_models.infer import DepthAnyCamera

    dac = DepthAnyCamera(ref.model, config=ref.config, runtime="onnx", graph_dir=tmp, threads=threads)
    rows = []
    for name, img, cam in images:
        out = dac.predict(img, cam)
        rows.append({"image": f"{name} {cam.width}x{cam.height}",
                     "vs_torch_sampler": _parity(out.range, out.valid, ref.predict(img, cam)),
                     "vs_cv2_sampler": _parity(out.range, out.valid, cv2_ref.predict(img, cam))})
    return {"per_image": rows, "worst_vs_torch_sampler": _worst([r["vs_torch_sampler"] for r in rows]),
            "worst_vs_cv2_sampler": _worst([r["vs_cv2_sampler"] for r in rows])}


def bench_model(name: str, images: List[Tuple[str, np.ndarray, Any]], repeats: int, threads: int,
                parity_photos: int, fp32_only: bool = False) -> Dict[str, Any]:
    _, image, cam = images[0]
    ref, cv2_ref, rows = _torch_rows(_source(name), cam, image, repeats, fp32_only)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        import cv2

        calib = [cv2.resize(im, (cam.width, cam.height), interpolation=cv2.INTER_AREA) for _, im, _ in images]
        rows += _graph_rows(ref, cam, image, calib, tmp, repeats, threads, fp32_only)
        parity = _photo_parity(ref, cv2_ref, images[:parity_photos], tmp, threads)
    warm = min(r["ms"] for r in rows[:2])  # the faster warm PyTorch fp32 predict
    for r in rows:
        if "ms" in r:
            r["x_torch_fp32"] = round(r["ms"] / warm, 3)
    plan = ref.plan(cam)
    return {"model": name, "speed_image": f"{images[0][0]} {cam.width}x{cam.height}",
            "patch": [plan.patch.height, plan.patch.width], "rows": rows, "parity": parity}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--models", nargs="+", default=["default"], help="'default' or registered model names")
    ap.add_argument("--repeats", type=int, default=3, help="timed calls after one warm-up (median)")
    ap.add_argument("--threads", type=int, default=2, help="torch, onnxruntime and OpenVINO threads")
    ap.add_argument("--parity-photos", type=int, default=len(PHOTOS),
                    help="photos compared for the first model (one export each)")
    ap.add_argument("--parity-photos-others", type=int, default=None,
                    help="photos compared for the other models (default --parity-photos)")
    ap.add_argument("--fp32-only", action="store_true", help="fp32 rows only, every model")
    ap.add_argument("--others-fp32-only", action="store_true",
                    help="the other models: fp32 rows only (torch, onnxruntime, OpenVINO; no bf16 / int8 -- bf16 "
                         "autocast is emulated on CPUs without native bfloat16, ~25x slower)")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    what, images = load_images()
    report: Dict[str, Any] = {"images": what, "cpu": os.cpu_count(), "threads": args.threads,
                              "loadavg_before": [round(v, 2) for v in os.getloadavg()], "torch": torch.__version__}
    others = args.parity_photos if args.parity_photos_others is None else args.parity_photos_others
    report["results"] = [bench_model(m, images, args.repeats, args.threads, args.parity_photos if i == 0 else others,
                                     fp32_only=args.fp32_only or (i > 0 and args.others_fp32_only)) for i, m in enumerate(args.models)]
    report["loadavg_after"] = [round(v, 2) for v in os.getloadavg()]
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
