"""The training config: a nested dict with defaults, presets, ``base:`` inheritance and dotted overrides.

:data:`DEFAULT_CONFIG` lists every key with its default; :func:`load_config` merges a preset or
file over it, applies ``--set`` style overrides and validates the result.
"""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Union

__all__ = ["DEFAULT_CONFIG", "CONFIG_DIR", "load_config", "list_presets", "preset_path", "parse_value"]

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"

#: Every key a training config may have, with its default.  Mappings marked free-form
#: (``model.overrides``, ``data.*.kwargs``, ``data.*.cameras``, ``transform.train``/``val``,
#: ``loss``) are passed on to the component that owns them.
DEFAULT_CONFIG: Dict[str, Any] = {
    "name": "run",
    "seed": 0,
    "model": {"name": "dac_tiny", "overrides": {}, "pretrained": False, "init_from": None},
    "data": {
        "train": {"dataset": "synthetic", "kwargs": {}, "cameras": None},
        "val": None,
        "num_workers": 0,
        "mp_context": "spawn",
    },
    "transform": {"kind": "dac", "train": {}, "val": {"augment": False}},
    "multi_res_ratios": [1.0],
    "loss": {"name": "silog"},
    "optim": {
        "lr": 2e-4,
        "backbone_lr": 5e-5,
        "weight_decay": 0.05,
        "betas": [0.9, 0.999],
        "schedule": "onecycle",
        "pct_start": 0.3,
        "div_factor": 1.0,
        "final_div_factor": 10.0,
        "cycle_momentum": True,
        "base_momentum": 0.85,
        "max_momentum": 0.95,
        "grad_clip": 1.0,
    },
    "train": {
        "steps": 100,
        "batch_size": 4,
        "accum_steps": 1,
        "precision": "fp32",
        "device": "auto",
        "sync_bn": False,
        "threads": None,
        "ema": {"enabled": False, "decay": 0.999, "every": 10, "eval": True},
    },
    "log": {
        "out_dir": "runs/{name}",
        "log_every": 10,
        "val_every": 0,
        "val_batches": 4,
        "val_batch_size": 4,
        "ckpt_every": 0,
        "keep_last": 2,
        "tensorboard": True,
        "progress": True,
        "resume": "auto",
    },
}
_FREE = {("model", "overrides"), ("data", "train"), ("data", "val"), ("transform", "train"),
         ("transform", "val"), ("loss",), ("model", "init_from")}
# mappings that a new value replaces instead of updating (a different dataset has other kwargs)
_REPLACE = {("data", "train"), ("data", "val")}


def list_presets() -> List[str]:
    """Names of the shipped YAML presets (``dac_models/configs/*.yaml``)."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))


def preset_path(name: str) -> Path:
    """Path of a shipped preset by name (``"tiny_cpu"``) or file name."""
    p = CONFIG_DIR / (name if name.endswith((".yaml", ".yml")) else f"{name}.yaml")
    if not p.is_file():
        raise ValueError(f"unknown preset {name!r}; shipped presets: {', '.join(list_presets())}")
    return p


def _is_free(kp: tuple) -> bool:
    return any(kp[: len(f)] == f for f in _FREE)


def _merge(base: Dict[str, Any], new: Mapping[str, Any], path: tuple = ()) -> Dict[str, Any]:
    out = dict(base)
    for k, v in new.items():
        kp = path + (k,)
        if not _is_free(kp) and k not in base:
            known = ", ".join(sorted(base))
            raise ValueError(f"unknown config key {'.'.join(kp)!r} (known at this level: {known})")
        if isinstance(out.get(k), dict) and isinstance(v, Mapping) and kp not in _REPLACE:
            out[k] = _merge(out[k], v, kp)
        else:
            out[k] = copy.deepcopy(dict(v) if isinstance(v, Mapping) else v)
    return out


def parse_value(text: str) -> Any:
    import yaml

    return yaml.safe_load(text)


def _set_dotted(cfg: Dict[str, Any], key: str, value: Any) -> Dict[str, Any]:
    parts = key.split(".")
    patch: Dict[str, Any] = {}
    cur = patch
    for p in parts[:-1]:
        cur[p] = {}
        cur = cur[p]
    cur[parts[-1]] = value
    return _merge(cfg, patch)


def load_config(config: Union[str, os.PathLike, Mapping[str, Any], None] = None,
                overrides: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """Load and validate a training config.

    Args:
        config: a preset name (:func:`list_presets`), a YAML/JSON file, a mapping or
            ``None`` (defaults).  A file may name a preset to start from with
            ``base: <preset or path>``.
        overrides: dotted keys to set afterwards, e.g. ``{"train.steps": 10}``.

    Returns:
        The full config dict (every key of :data:`DEFAULT_CONFIG`).
    """
    import yaml

    if config is None:
        data: Dict[str, Any] = {}
    elif isinstance(config, Mapping):
        data = copy.deepcopy(dict(config))
    else:
        s = os.fspath(config)
        path = Path(s)
        if not path.is_file():
            path = preset_path(s)
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
        if not isinstance(data, dict):
            raise ValueError(f"config file {str(path)!r} must hold a mapping, got {type(data).__name__}")
    base = data.pop("base", None)
    cfg = load_config(base) if base is not None else copy.deepcopy(DEFAULT_CONFIG)
    # a different pipeline / model starts from empty settings instead of the base's
    tr = data.get("transform")
    if isinstance(tr, Mapping) and tr.get("kind", cfg["transform"]["kind"]) != cfg["transform"]["kind"]:
        cfg["transform"] = {"kind": tr["kind"], "train": {}, "val": {}}
    md = data.get("model")
    if isinstance(md, Mapping) and md.get("name", cfg["model"]["name"]) != cfg["model"]["name"]:
        cfg["model"] = {**cfg["model"], "overrides": {}}
    cfg = _merge(cfg, data)
    ov = dict(overrides or {})
    if "transform.kind" in ov and ov["transform.kind"] != cfg["transform"]["kind"]:
        cfg["transform"] = {"kind": ov.pop("transform.kind"), "train": {}, "val": {}}
    if "model.name" in ov and ov["model.name"] != cfg["model"]["name"]:
        cfg["model"] = {**cfg["model"], "name": ov.pop("model.name"), "overrides": {}}
    for k, v in ov.items():
        cfg = _set_dotted(cfg, k, v)
    _validate(cfg)
    return cfg


def _validate(cfg: Dict[str, Any]) -> None:
    t, o, lg = cfg["train"], cfg["optim"], cfg["log"]
    for key in ("steps", "batch_size", "accum_steps"):
        v = t[key]
        if isinstance(v, bool) or not isinstance(v, int) or v <= 0:
            raise ValueError(f"train.{key} must be a positive int, got {v!r}")
    if t["precision"] not in ("fp32", "bf16", "fp16"):
        raise ValueError(f"train.precision must be 'fp32', 'bf16' or 'fp16', got {t['precision']!r}")
    if t["device"] not in ("auto", "cpu", "cuda") and not str(t["device"]).startswith("cuda:"):
        raise ValueError(f"train.device must be 'auto', 'cpu' or 'cuda', got {t['device']!r}")
    if o["schedule"] not in ("onecycle", "constant", "cosine"):
        raise ValueError(f"optim.schedule must be 'onecycle', 'constant' or 'cosine', got {o['schedule']!r}")
    for key in ("lr", "weight_decay"):
        if not (isinstance(o[key], (int, float)) and o[key] >= 0):
            raise ValueError(f"optim.{key} must be a number >= 0, got {o[key]!r}")
    ratios = cfg["multi_res_ratios"]
    if not isinstance(ratios, (list, tuple)) or not ratios or not all(0 < float(r) <= 1 for r in ratios):
        raise ValueError(f"multi_res_ratios must be a non-empty list of ratios in (0, 1], got {ratios!r}")
    if cfg["transform"]["kind"] not in ("dac", "perspective", "metric3d"):
        raise ValueError(f"transform.kind must be 'dac' or 'perspective', got {cfg['transform']['kind']!r}")
    for key in ("log_every", "val_every", "ckpt_every", "val_batches", "keep_last"):
        if isinstance(lg[key], bool) or not isinstance(lg[key], int) or lg[key] < 0:
            raise ValueError(f"log.{key} must be an int >= 0, got {lg[key]!r}")
    if cfg["data"]["mp_context"] not in ("spawn", "forkserver", "fork"):
        raise ValueError(f"data.mp_context must be 'spawn', 'forkserver' or 'fork', got {cfg['data']['mp_context']!r}")
    ema = t["ema"]
    if not 0 < float(ema["decay"]) < 1:
        raise ValueError(f"train.ema.decay must lie in (0, 1), got {ema['decay']!r}")
