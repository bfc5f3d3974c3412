"""Batched / tensor camera parameters (issue 17): what they cost and what they save.

1. Scalar cameras (float parameters) must not get slower: project / unproject of
   ``--n`` points for four models, NumPy float64 and Torch CPU float32.  With
   ``--reference DIR`` (a checkout of camgeo from before the change, e.g.
   ``git worktree add /tmp/camgeo-ref <commit>``) the same timings run in a
   subprocess importing ``DIR``'s camgeo, interleaved with this tree's, and the
   table shows the ratio (target: within +-10 %).
2. ``B`` cameras in one batched call against a Python loop over ``B`` scalar cameras
   (NumPy and Torch CPU), and the batched call with parameter gradients (forward +
   backward) for Torch.

Single thread (``torch.set_num_threads(1)``), best of ``--repeat``; CPU time of the
process by default (``--clock wall`` for wall time), so time spent waiting for a core on
a shared machine does not count -- but caches and memory bandwidth are still shared:
say so when quoting numbers.

Run:  python benchmarks/bench_batched.py                      (~30 s)
      python benchmarks/bench_batched.py --reference /tmp/camgeo-ref --markdown
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from typing import Any, Callable, Dict, List, Tuple

import bench_cameras  # noqa: E402  (benchmarks/ is on sys.path when this script runs)
import numpy as np
from bench_cameras import best_time, directions_cone

CAMS: Dict[str, Dict[str, Any]] = {
    "pinhole": dict(width=1280, height=960, fx=702.4, fy=701.9, cx=640.3, cy=479.6),
    "kannala_brandt": dict(width=1344, height=1344, fx=340.2, fy=339.7, cx=671.8, cy=672.4,
                           k1=0.05, k2=-0.01, k3=0.002, k4=-0.0003),
    "opencv": dict(width=1280, height=960, fx=702.4, fy=701.9, cx=640.3, cy=479.6, k1=-0.25, k2=0.08,
                   p1=2e-4, p2=-3e-4, k3=-0.01),
    "double_sphere": dict(width=512, height=512, fx=158.3, fy=158.2, cx=254.9, cy=256.9, xi=-0.2, alpha=0.6),
}
CONE_DEG = {"pinhole": 40.0, "kannala_brandt": 120.0, "opencv": 40.0, "double_sphere": 100.0}


def scalar_timings(n: int, repeat: int) -> Dict[str, float]:
    """Seconds per call for every (model, framework, op) on scalar cameras."""
    import torch

    import camgeo

    out: Dict[str, float] = {}
    for name, kw in CAMS.items():
        cam = camgeo.model_class(name)(**kw)
        pts = directions_cone(n, CONE_DEG[name], seed=1)
        uv, _ = cam.project(pts)
        for fw, x, q in (("numpy f64", pts, uv),
                         ("torch f32", torch.from_numpy(pts).float(), torch.from_numpy(uv).float())):
            out[f"{name}|{fw}|project"] = best_time(lambda c=cam, a=x: c.project(a), repeat)
            out[f"{name}|{fw}|unproject"] = best_time(lambda c=cam, a=q: c.unproject(a), repeat)
    return out


def run_reference(ref: str, n: int, repeat: int, clock: str) -> Dict[str, float]:
    """:func:`scalar_timings` in a subprocess importing camgeo from the checkout ``ref``."""
    env = dict(os.environ, PYTHONPATH=os.path.abspath(ref))
    cmd = [sys.executable, os.path.abspath(__file__), "--scalar-json", "--n", str(n), "--repeat", str(repeat),
           "--clock", clock]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, check=True,
                         cwd=os.path.dirname(os.path.abspath(__file__)))
    return json.loads(res.stdout.strip().splitlines()[-1])


def batched_rows(b: int, n: int, repeat: int) -> Tuple[List[List[str]], List[List[str]]]:
    import torch

    import camgeo

    rng = np.random.default_rng(2)
    kw = CAMS["kannala_brandt"]
    singles = [camgeo.KannalaBrandt(**{**kw, "fx": kw["fx"] * (1 + 0.01 * i), "k1": kw["k1"] + 0.001 * i})
               for i in range(b)]
    batch = camgeo.stack(singles)
    pts = directions_cone(b * n, 100.0, seed=3).reshape(b, n, 3) * rng.uniform(1, 5, (b, n, 1))
    uv, _ = batch.project(pts)
    rows = []
    for fw in ("numpy f64", "torch f32"):
        if fw.startswith("torch"):
            cam_b = batch.to(dtype=torch.float32)
            x, q = torch.from_numpy(pts).float(), torch.from_numpy(uv).float()
        else:
            cam_b, x, q = batch, pts, uv
        for op in ("project", "unproject"):
            arg = x if op == "project" else q
            fn = getattr(cam_b, op)
            t_b = best_time(lambda f=fn, a=arg: f(a), repeat)
            t_l = best_time(lambda o=op, a=arg: [getattr(c, o)(a[i]) for i, c in enumerate(singles)], repeat)
            rows.append([f"{op} B={b} x N={n}", fw, f"{t_b * 1e3:.2f}", f"{t_l * 1e3:.2f}", f"{t_l / t_b:.2f}"])
    # with parameter gradients (Torch float64): one batched call, forward + backward
    params = {k: torch.tensor(v, dtype=torch.float64, requires_grad=True) for k, v in batch.params.items()}
    x64, q64 = torch.from_numpy(pts), torch.from_numpy(uv)

    def grad_call(op: str) -> Callable[[], Any]:
        def run() -> None:
            cam = camgeo.KannalaBrandt(width=kw["width"], height=kw["height"], **params)
            getattr(cam, op)(x64 if op == "project" else q64)[0].sum().backward()
        return run

    grads = []
    for op in ("project", "unproject"):
        t_g = best_time(grad_call(op), repeat)
        t_f = best_time(lambda o=op: getattr(batch.to(dtype=torch.float64), o)(x64 if o == "project" else q64), repeat)
        grads.append([f"{op} B={b} x N={n}", "torch f64", f"{t_f * 1e3:.2f}", f"{t_g * 1e3:.2f}", f"{t_g / t_f:.2f}"])
    return rows, grads


def table(headers: List[str], rows: List[List[str]], markdown: bool) -> str:
    if markdown:
        lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    widths = [max(len(str(x)) for x in col) for col in zip(headers, *rows)]
    fmt = "  ".join(f"{{:<{w}}}" for w in widths)
    return "\n".join([fmt.format(*headers)] + [fmt.format(*r) for r in rows])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000, help="points per scalar call (default 100000)")
    ap.add_argument("--b", type=int, default=16, help="cameras in the batch (default 16)")
    ap.add_argument("--nb", type=int, default=20_000, help="points per camera in the batch (default 20000)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rounds", type=int, default=3, help="interleaved rounds against --reference (default 3)")
    ap.add_argument("--reference", help="a camgeo checkout from before the change, timed in a subprocess")
    ap.add_argument("--clock", choices=("cpu", "wall"), default="cpu")
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--scalar-json", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    bench_cameras.CLOCK = time.process_time if args.clock == "cpu" else time.perf_counter
    if args.scalar_json:  # (the reference subprocess)
        print(json.dumps(scalar_timings(args.n, args.repeat)))
        return
    new: Dict[str, float] = {}
    ref: Dict[str, float] = {}
    here = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    for _ in range(args.rounds if args.reference else 1):
        # both trees timed the same way: a fresh subprocess each, interleaved
        timed = run_reference(here, args.n, args.repeat, args.clock) if args.reference else scalar_timings(
            args.n, args.repeat)
        for k, v in timed.items():
            new[k] = min(new.get(k, math.inf), v)
        if args.reference:
            for k, v in run_reference(args.reference, args.n, args.repeat, args.clock).items():
                ref[k] = min(ref.get(k, math.inf), v)
    print(f"# Scalar cameras, {args.n} points, ms per call ({args.clock} time, 1 thread)")
    rows = []
    for k, v in new.items():
        model, fw, op = k.split("|")
        r = ref.get(k)
        rows.append([model, fw, op, f"{v * 1e3:.2f}", f"{r * 1e3:.2f}" if r else "-", f"{v / r:.3f}" if r else "-"])
    print(table(["model", "framework", "op", "this tree", "reference", "ratio"], rows, args.markdown))
    print(f"\n# Kannala-Brandt batch of {args.b} different cameras: one batched call vs a loop (ms)")
    rows, grads = batched_rows(args.b, args.nb, args.repeat)
    print(table(["call", "framework", "batched", "loop of scalar cameras", "speed-up"], rows, args.markdown))
    print("\n# The batched call with gradients w.r.t. every parameter (camera built + forward + backward, ms)")
    print(table(["call", "framework", "forward only", "with d/dparams", "ratio"], grads, args.markdown))


if __name__ == "__main__":
    main()
