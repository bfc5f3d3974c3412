"""``dac train`` / ``python -m dac_models.train``: parse the arguments, load the config, train."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Dict, Optional, Sequence

from .config import list_presets, load_config, parse_value
from .trainer import train

__all__ = ["main"]


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="dac train", description="Train a DAC model from a YAML config.")
    ap.add_argument("--config", required=True, help=f"preset ({', '.join(list_presets())}) or YAML/JSON file")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a config key (dotted, YAML value), e.g. --set train.steps=10")
    ap.add_argument("--out-dir", help="output directory (log.out_dir)")
    ap.add_argument("--steps", type=int, help="number of optimiser steps (train.steps)")
    ap.add_argument("--no-resume", action="store_true", help="start fresh even if a checkpoint exists")
    ap.add_argument("--print-config", action="store_true", help="print the resolved config and exit")
    return ap


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Command-line entry point (``dac train`` / ``python -m dac_models.train``).

    Args:
        argv: arguments without the program name (default ``sys.argv[1:]``).

    Returns:
        Process exit status (0 on success, 2 on a config error).
    """
    args = _parser().parse_args(argv)
    overrides: Dict[str, Any] = {}
    for item in args.set:
        if "=" not in item:
            print(f"dac train: --set expects KEY=VALUE, got {item!r}", file=sys.stderr)
            return 2
        k, v = item.split("=", 1)
        overrides[k.strip()] = parse_value(v)
    if args.out_dir:
        overrides["log.out_dir"] = args.out_dir
    if args.steps is not None:
        overrides["train.steps"] = args.steps
    if args.no_resume:
        overrides["log.resume"] = False
    try:
        cfg = load_config(args.config, overrides)
    except ValueError as exc:
        print(f"dac train: {exc}", file=sys.stderr)
        return 2
    if args.print_config:
        import yaml

        print(yaml.safe_dump(cfg, sort_keys=False))
        return 0
    logs = train(cfg)
    if logs.get("rank", 0) == 0:
        print(json.dumps({k: v for k, v in logs.items() if isinstance(v, (int, float, str))}, indent=2))
    return 0

