"""``dac models``, ``dac download``, ``dac export``: the registry, the released weights, the shipped weights."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional

from camgeo.cli._util import UsageError, check_writable

from ._common import CLIError


def _pretrained_rows(online: bool = False) -> List[Dict[str, Any]]:
    """The shipped models and the released ones, with what is on disk.

    ``size`` is the bytes on disk (``None`` when not cached).  ``online``: ``hub_size`` is the
    bytes the hub gives for the release's files (one ``HEAD`` each; the first failure is one
    warning and the other rows are not asked); otherwise nothing touches the network.
    """
    from ..weights.checkpoint import DEFAULT_MODEL_NAME, SHIPPED_MODELS, WEIGHTS_DIR
    from ..weights.hub import HubError, cached_files, remote_sizes
    from ..weights.pretrained import get_pretrained_cfg, list_pretrained

    rows = []
    short = {stem: key for key, stem in SHIPPED_MODELS.items()}
    for w in sorted(WEIGHTS_DIR.glob("*.safetensors")):
        if w.with_suffix(".json").is_file():
            key = short.get(w.stem)
            rows.append({"name": w.stem, "source": "shipped", "path": str(w), "available": True,
                         "size": w.stat().st_size + w.with_suffix(".json").stat().st_size, "revision": None,
                         "spec": key or str(w),
                         "description": "shipped with dac_models" + (f" (the {key} model)" if key else "")})
    if not any(r["spec"] == "default" for r in rows):
        rows.insert(0, {"name": DEFAULT_MODEL_NAME, "source": "shipped", "path": "", "available": False, "size": None,
                        "revision": None, "spec": "default", "description": "the default model (not produced yet)"})
    asking = online
    for name in list_pretrained():
        cfg = get_pretrained_cfg(name)
        files = cached_files(cfg)
        weights = files[cfg.filename]
        row = {"name": name, "source": f"hub:{cfg.hf_hub_id}", "path": weights["path"] or "",
               "available": weights["path"] is not None,
               "size": sum(f["size"] or 0 for f in files.values()) if weights["path"] else None, "hub_size": None,
               "revision": weights["revision"], "spec": name, "files": files, "description": cfg.description}
        if asking:
            try:
                sizes = remote_sizes(cfg)
            except HubError as exc:
                print(f"dac models: warning: {exc}; the sizes of files not cached stay unknown", file=sys.stderr)
                asking = False
            else:
                row["hub_size"] = sum(sizes.values()) if all(v is not None for v in sizes.values()) else None
        rows.append(row)
    return rows


def _size(n: Optional[int]) -> str:
    if n is None:
        return "-"
    for unit in ("B", "KB", "MB", "GB"):
        if n < 1024 or unit == "GB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024  # type: ignore[assignment]
    return str(n)  # pragma: no cover


def _print_pretrained(rows: List[Dict[str, Any]]) -> None:
    from ..weights.hub import cache_dir

    print(f"Pretrained weights (hub cache: {cache_dir()}; `dac download NAME` fetches, `--weights NAME` uses):")
    unknown = False
    for r in rows:
        state = "cached" if r["available"] and r["source"] != "shipped" else ("shipped" if r["available"] else
                                                                             "missing")
        size = r["size"] if r["available"] else r.get("hub_size")
        unknown |= size is None and r["source"] != "shipped"
        rev = f"  rev {r['revision'][:12]}" if r.get("revision") else ""
        print(f"  {r['name']:<26} {state:<8} {_size(size) if size is not None else '?':>9}  {r['description']}{rev}")
    if unknown:
        print("  (sizes: on disk for cached files; `dac models --pretrained --online` asks the hub for the others)")


def _cmd_models(args: argparse.Namespace) -> int:
    from ..registry import get_registry

    reg = get_registry()
    if args.pretrained:
        rows = _pretrained_rows(args.online)
        if args.json:
            print(json.dumps({"pretrained": rows}, indent=2))
        else:
            _print_pretrained(rows)
        return 0
    doc: Dict[str, Any] = {"backbones": [], "heads": [], "models": [], "pretrained": _pretrained_rows(args.online)}
    _EXTENSIONS = (("dataset", "datasets"), ("camera_format", "camera_formats"), ("command", "commands"))
    for kind, key in (("backbone", "backbones"), ("head", "heads"), *_EXTENSIONS):
        doc[key] = [{"name": e.name, "plugin": e.plugin, "description": e.description} for e in reg.entries(kind)]
    from ..factory import get_model_config

    for e in reg.entries("model"):
        try:
            c = get_model_config(e.name)
            doc["models"].append({"name": e.name, "backbone": c.backbone, "head": c.head, "erp_height": c.erp_height,
                                  "patch_size": list(c.patch_size), "plugin": e.plugin, "description": e.description})
        except Exception as exc:  # noqa: BLE001 - list what works, flag what does not
            doc["models"].append({"name": e.name, "plugin": e.plugin, "error": f"{type(exc).__name__}: {exc}"})
    if args.json:
        print(json.dumps(doc, indent=2))
        return 0
    print("Backbones (also any timm model as timm:<name>):")
    for r in doc["backbones"]:
        print(f"  {r['name']:<34} {r['description']}  [{r['plugin']}]")
    print("Heads:")
    for r in doc["heads"]:
        print(f"  {r['name']:<34} {r['description']}  [{r['plugin']}]")
    print("Model configs (untrained structures: dac_models.create_model(name)):")
    for r in doc["models"]:
        if "error" in r:
            print(f"  {r['name']:<34} ERROR {r['error']}")
        else:
            print(f"  {r['name']:<34} {r['backbone']} + {r['head']}, ERP {r['erp_height']}, patch "
                  f"{r['patch_size'][0]}x{r['patch_size'][1]}")
    for _, key in _EXTENSIONS:  # what plugins add beyond the network parts (built-ins are not listed here)
        if doc[key]:
            print(f"{key.replace('_', ' ').capitalize()} from plugins:")
            for r in doc[key]:
                print(f"  {r['name']:<34} {r['description']}  [{r['plugin']}]")
    _print_pretrained(doc["pretrained"])
    return 0


def _cmd_download(args: argparse.Namespace) -> int:
    from ..registry import UnknownNameError, get_registry
    from ..weights.hub import fetch_pretrained, offline
    from ..weights.pretrained import get_pretrained_cfg, list_pretrained

    if offline():
        raise CLIError("HF_HUB_OFFLINE is set: downloading is off (unset it to fetch; `dac models --pretrained` "
                       "shows what is cached)")
    names = list_pretrained() if args.names == ["all"] else args.names
    cfgs = []
    for name in names:
        try:
            cfgs.append(get_pretrained_cfg(get_registry().resolve_alias(name)))
        except UnknownNameError as exc:
            raise CLIError(f"{exc} (or 'all')") from None
    for cfg in cfgs:
        got = fetch_pretrained(cfg, download=True, verify=True, force=args.force)
        files = ", ".join(f"{Path(p).name} ({_size(Path(p).stat().st_size)})" for p in (got.weights, got.config) if p)
        what = "downloaded" if got.downloaded else "already cached"
        print(f"dac download: {cfg.name}: {what}, sha256 verified against the hub: {files}; revision "
              f"{got.revision or '?'}; in {Path(got.weights).parent}")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from ..infer import default_weights_path, export_checkpoint

    if args.format == "onnx":
        from .deploy import export_onnx_command

        return export_onnx_command(args)
    if args.checkpoint is None:
        raise UsageError("dac export needs CHECKPOINT (or --format onnx with --camera)")
    if args.weights is not None or args.camera is not None or args.network_only:
        raise UsageError("--weights, --camera and --network-only apply to --format onnx")

    dst = Path(args.output) if args.output is not None else default_weights_path()
    if dst.suffix != ".safetensors":
        raise UsageError(f"-o {dst}: the weights file must end in .safetensors (its .json is written beside it)")
    check_writable(dst, "-o", parents=True)
    p = export_checkpoint(args.checkpoint, dst, ema=args.ema)
    print(f"dac export: wrote {p} and {p.with_suffix('.json')}")
    return 0


def add_parsers(sub: Any) -> None:
    """``models``, ``download`` and ``export``: the registry, released weights, shipped weights."""
    p = sub.add_parser("models", help="list backbones, heads, model configs and pretrained weights",
                       description="List what the registry holds (backbones, heads, model configs, from every "
                                   "plugin) and the pretrained weights: the shipped ones and the released ones, "
                                   "cached or missing, with their sizes and revision. Reads no network unless "
                                   "--online.")
    p.add_argument("--json", action="store_true", help="print one JSON document instead of the text listing")
    p.add_argument("--pretrained", action="store_true",
                   help="only the models with weights: the shipped ones and the released ones, cached or missing")
    p.add_argument("--online", action="store_true",
                   help="ask the hub for the sizes of released files that are not cached (one HEAD request each; "
                        "HF_ENDPOINT honoured)")
    p.set_defaults(func=_cmd_models)

    p = sub.add_parser("download", help="fetch released weights into the Hugging Face cache and verify them",
                       description="Download released weights (dac models --pretrained lists them) into the standard "
                                   "Hugging Face cache (HF_HOME / HF_HUB_CACHE; HF_ENDPOINT and HF_TOKEN are honoured) "
                                   "and check each file's SHA-256 against the hub; cached files are re-checked.")
    p.add_argument("names", nargs="+", metavar="NAME", help="released names (arch.tag), or 'all'")
    p.add_argument("--force", action="store_true", help="download again even when cached")
    p.set_defaults(func=_cmd_download)

    p = sub.add_parser("export", help="write a training checkpoint as shipped weights (.safetensors + .json), or "
                                      "an ONNX graph for one camera (--format onnx)",
                       description="Write the weights of a training checkpoint as a .safetensors file with its "
                                   ".json config beside it, the format --weights and dac_models.load read; or, with "
                                   "--format onnx, one ONNX graph of the whole predictor for one camera "
                                   "(docs/dac/deploy.md).")
    p.add_argument("checkpoint", metavar="CHECKPOINT", nargs="?", default=None,
                   help="a run directory (its latest checkpoint), a checkpoint directory, or a .safetensors file")
    p.add_argument("-o", "--output", default=None, metavar="OUT.safetensors",
                   help="the weights file to write; OUT.json is written beside it (default: the shipped default "
                        "model inside the installed package, replacing it)")
    p.add_argument("--ema", action="store_true",
                   help="export the exponential-moving-average weights (ema.safetensors) instead of the model's")
    from .deploy import add_onnx_arguments

    add_onnx_arguments(p)
    p.set_defaults(func=_cmd_export)
