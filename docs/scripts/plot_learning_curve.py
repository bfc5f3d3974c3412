"""Learning curve of a training run: train loss and validation delta1 / AbsRel against step.

Usage:  python docs/scripts/plot_learning_curve.py RUN_DIR [RUN_DIR2 ...] [-o docs/images/learning_curve_default.png]

Reads ``RUN_DIR/train.csv`` and ``RUN_DIR/val.csv`` (written by ``dac train``).  Several runs
are stages of one training (each continues the previous one's weights): their steps are
concatenated and a dashed line marks where each later stage starts.  With ``--overlay`` they are
separate runs (seeds, rows of an experiment) drawn on the same axes, one colour per method (the
folder name without ``_s<seed>``), the train loss smoothed.

    python docs/scripts/plot_learning_curve.py --overlay docs/data/learning_curves/exp_w3/*_s? \
        -o docs/images/learning_curves_exp_w3.png
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path
from typing import Dict, List, Optional


def _read(path: Path) -> Dict[str, List[float]]:
    cols: Dict[str, List[float]] = {}
    if not path.is_file():
        return cols
    with open(path, encoding="utf-8", newline="") as fh:
        for row in csv.DictReader(fh):
            for k, v in row.items():
                try:
                    cols.setdefault(k, []).append(float(v))
                except (TypeError, ValueError):
                    pass
    return cols


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, nargs="+")
    ap.add_argument("-o", "--output", type=Path, default=Path("docs/images/learning_curve_default.png"))
    ap.add_argument("--title", default=None)
    ap.add_argument("--overlay", action="store_true", help="separate runs on the same axes (not stages)")
    args = ap.parse_args(argv)
    if args.overlay:
        return _overlay(args.runs, args.output, args.title)
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    tr: Dict[str, List[float]] = {}
    va: Dict[str, List[float]] = {}
    starts: List[float] = []
    offset = 0.0
    for run in args.runs:
        t, v = _read(run / "train.csv"), _read(run / "val.csv")
        if not t.get("step"):
            raise SystemExit(f"error: no training rows in {run / 'train.csv'}")
        for src, dst in ((t, tr), (v, va)):
            for k, col in src.items():
                dst.setdefault(k, []).extend([x + offset for x in col] if k == "step" else col)
        if offset:
            starts.append(offset)
        offset += max(t["step"])
    fig = Figure(figsize=(10, 3.6))
    FigureCanvasAgg(fig)
    ax1, ax2 = fig.subplots(1, 2)
    step, loss = tr["step"], tr["loss"]
    for x in starts:
        for ax in (ax1, ax2):
            ax.axvline(x, color="0.4", ls="--", lw=0.8)
        ax1.text(x, min(loss), " stage 2", fontsize=8, va="bottom")
    ax1.plot(step, loss, color="0.75", lw=0.8, label="train loss (per log step)")
    k = 10
    if len(loss) > k:
        smooth = [sum(loss[max(0, i - k + 1):i + 1]) / len(loss[max(0, i - k + 1):i + 1]) for i in range(len(loss))]
        ax1.plot(step, smooth, color="C0", lw=1.5, label=f"train loss ({k}-point mean)")
    ax1.set_xlabel("step")
    ax1.set_ylabel("SILog loss (x10)")
    ax1.legend(fontsize=8)
    ax1.grid(alpha=0.3)
    if va.get("step"):
        d1 = next((va[c] for c in ("d1", "delta1") if c in va), None)
        ar = va.get("abs_rel")
        if d1 is not None:
            ax2.plot(va["step"], d1, "o-", color="C2", label="val δ1 ↑")
        if ar is not None:
            ax2.plot(va["step"], ar, "s-", color="C3", label="val AbsRel ↓")
        ax2.set_ylim(0, 1)
        ax2.legend(fontsize=8)
    ax2.set_xlabel("step")
    ax2.set_title("validation (synthetic pinholes, held-out seeds)", fontsize=9)
    ax2.grid(alpha=0.3)
    fig.suptitle(args.title or f"learning curve: {', '.join(r.name for r in args.runs)}", fontsize=10)
    fig.tight_layout()
    args.output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(str(args.output), dpi=90)
    print(args.output)
    return 0


def _smooth(values: List[float], k: int = 10) -> List[float]:
    return [sum(values[max(0, i - k + 1):i + 1]) / len(values[max(0, i - k + 1):i + 1]) for i in range(len(values))]


def _overlay(runs: List[Path], output: Path, title: Optional[str] = None) -> int:
    import re

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(12, 3.6))
    FigureCanvasAgg(fig)
    ax1, ax2, ax3 = fig.subplots(1, 3)
    colours: Dict[str, str] = {}
    for run in sorted(runs):
        t, v = _read(run / "train.csv"), _read(run / "val.csv")
        if not t.get("step"):
            raise SystemExit(f"error: no training rows in {run / 'train.csv'}")
        method = re.sub(r"_s\d+$", "", run.name)
        first = method not in colours
        c = colours.setdefault(method, f"C{len(colours)}")
        ax1.plot(t["step"], _smooth(t["loss"]), color=c, lw=1.2, label=method if first else None)
        if v.get("step"):
            ax2.plot(v["step"], v.get("d1") or v["delta1"], "o-", color=c, ms=3, lw=1, label=method if first else None)
            ax3.plot(v["step"], v["abs_rel"], "s-", color=c, ms=3, lw=1)
    for ax, name in ((ax1, "train loss (SILog x10, 10-point mean)"), (ax2, "val δ1 ↑"), (ax3, "val AbsRel ↓")):
        ax.set_xlabel("step")
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
    ax1.legend(fontsize=7)
    fig.suptitle(title or f"{len(runs)} runs, one line each (colour = method)", fontsize=10)
    fig.tight_layout()
    output.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(str(output), dpi=90)
    print(output)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
