"""The training config: frozen dataclasses with defaults, presets, ``base:`` inheritance and dotted overrides.

:class:`TrainConfig` (and its sections) lists every key with its default and validates values;
:func:`load_train_config` merges a preset or file over the defaults, applies ``--set`` style
overrides (``a.b.c=v`` merges, siblings are kept) and builds it; unknown keys are errors naming
the dotted key path.  :func:`load_config` gives the same config as a plain dict.
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple, Union

from .._typed import from_mapping, to_plain

__all__ = ["TrainConfig", "ModelSection", "DataSection", "TransformSection", "OptimSection", "TrainSection",
           "EMASection", "LogSection", "DEFAULT_CONFIG", "CONFIG_DIR", "load_config", "load_train_config",
           "list_presets", "preset_path", "parse_value"]

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"

def _positive_int(value: Any, key: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise ValueError(f"{key} must be a positive int, got {value!r}")


def _count(value: Any, key: str) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{key} must be an int >= 0, got {value!r}")


def _one_of(value: Any, key: str, allowed: Tuple[str, ...]) -> None:
    if value not in allowed:
        names = ", ".join(repr(a) for a in allowed[:-1]) + f" or {allowed[-1]!r}"
        raise ValueError(f"{key} must be {names}, got {value!r}")


@dataclass(frozen=True)
class ModelSection:
    """``model``: a registered model name, :class:`~dac_models.config.DACConfig` field overrides,
    ``pretrained`` (passed to the backbone factory) and ``init_from`` (a checkpoint to start from)."""

    name: str = "dac_tiny"
    overrides: Dict[str, Any] = field(default_factory=dict)
    pretrained: Any = False
    init_from: Any = None


@dataclass(frozen=True)
class DataSection:
    """``data``: ``train`` / ``val`` are dataset specs (``{dataset, kwargs, cameras}``) or lists of
    them, read by :func:`dac_models.train.data.build_dataset`; DataLoader workers."""

    train: Any = field(default_factory=lambda: {"dataset": "synthetic", "kwargs": {}, "cameras": None})
    val: Any = None
    num_workers: int = 0
    mp_context: str = "spawn"

    def __post_init__(self) -> None:
        _one_of(self.mp_context, "data.mp_context", ("spawn", "forkserver", "fork"))


@dataclass(frozen=True)
class TransformSection:
    """``transform``: the pipeline ``kind`` and its settings for training and validation
    (validated by the transform's own config dataclass)."""

    kind: str = "dac"
    train: Dict[str, Any] = field(default_factory=dict)
    val: Dict[str, Any] = field(default_factory=lambda: {"augment": False})
    #: run the training transform on the training device, a batch per call
    #: (``DACTransform.batch``); the DataLoader workers then only read samples
    on_device: bool = False

    def __post_init__(self) -> None:
        _one_of(self.kind, "transform.kind", ("dac", "perspective", "metric3d"))
        if not isinstance(self.on_device, bool):
            raise TypeError(f"transform.on_device must be true or false, got {self.on_device!r}")
        if self.on_device and self.kind != "dac":
            raise ValueError(f"transform.on_device needs transform.kind 'dac' (the batched DAC transform), "
                             f"got {self.kind!r}")


@dataclass(frozen=True)
class OptimSection:
    """``optim``: AdamW with a backbone learning rate, the LR schedule and gradient clipping."""

    lr: float = 2e-4
    backbone_lr: Optional[float] = 5e-5
    weight_decay: float = 0.05
    betas: Tuple[float, float] = (0.9, 0.999)
    schedule: str = "onecycle"
    pct_start: float = 0.3
    div_factor: float = 1.0
    final_div_factor: float = 10.0
    cycle_momentum: bool = True
    base_momentum: float = 0.85
    max_momentum: float = 0.95
    grad_clip: Optional[float] = 1.0

    def __post_init__(self) -> None:
        _one_of(self.schedule, "optim.schedule", ("onecycle", "constant", "cosine"))
        for key in ("lr", "weight_decay"):
            v = getattr(self, key)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and v >= 0):
                raise ValueError(f"optim.{key} must be a number >= 0, got {v!r}")
        b = self.betas
        if not (isinstance(b, (tuple, list)) and len(b) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool) and 0 <= x < 1 for x in b)):
            raise ValueError(f"optim.betas must be a pair of numbers in [0, 1), got {b!r}")


@dataclass(frozen=True)
class EMASection:
    """``train.ema``: an exponential moving average of the weights, updated every ``every`` steps."""

    enabled: bool = False
    decay: float = 0.999
    every: int = 10
    eval: bool = True

    def __post_init__(self) -> None:
        if not 0 < float(self.decay) < 1:
            raise ValueError(f"train.ema.decay must lie in (0, 1), got {self.decay!r}")


@dataclass(frozen=True)
class TrainSection:
    """``train``: steps, the global batch, gradient accumulation, precision, device, threads, EMA."""

    steps: int = 100
    batch_size: int = 4
    accum_steps: int = 1
    precision: str = "fp32"
    device: str = "auto"
    sync_bn: bool = False
    threads: Optional[int] = None
    ema: EMASection = field(default_factory=EMASection)

    def __post_init__(self) -> None:
        for key in ("steps", "batch_size", "accum_steps"):
            _positive_int(getattr(self, key), f"train.{key}")
        _one_of(self.precision, "train.precision", ("fp32", "bf16", "fp16", "auto"))
        if self.device not in ("auto", "cpu", "cuda") and not str(self.device).startswith("cuda:"):
            raise ValueError(f"train.device must be 'auto', 'cpu' or 'cuda', got {self.device!r}")


@dataclass(frozen=True)
class LogSection:
    """``log``: the output folder (``{name}`` is the run name), logging, validation and checkpoints."""

    out_dir: str = "runs/{name}"
    log_every: int = 10
    val_every: int = 0
    val_batches: int = 4
    val_batch_size: int = 4
    ckpt_every: int = 0
    keep_last: int = 2
    tensorboard: bool = True
    progress: bool = True
    resume: Any = "auto"

    def __post_init__(self) -> None:
        for key in ("log_every", "val_every", "ckpt_every", "val_batches", "keep_last"):
            _count(getattr(self, key), f"log.{key}")


@dataclass(frozen=True)
class TrainConfig:
    """A whole training config: frozen, every key known, YAML round trip.

    ``model.overrides``, ``data.train`` / ``data.val``, ``transform.train`` / ``transform.val`` and
    ``loss`` are free-form mappings handed to the component that owns and validates them.
    :meth:`to_dict` is the plain form written to ``config.yaml`` and into checkpoints;
    :meth:`from_dict` reads it back (``TrainConfig.from_dict(cfg.to_dict()) == cfg``).
    """

    name: str = "run"
    seed: int = 0
    model: ModelSection = field(default_factory=ModelSection)
    data: DataSection = field(default_factory=DataSection)
    transform: TransformSection = field(default_factory=TransformSection)
    multi_res_ratios: Tuple[float, ...] = (1.0,)
    loss: Dict[str, Any] = field(default_factory=lambda: {"name": "silog"})
    optim: OptimSection = field(default_factory=OptimSection)
    train: TrainSection = field(default_factory=TrainSection)
    log: LogSection = field(default_factory=LogSection)

    def __post_init__(self) -> None:
        ratios = self.multi_res_ratios
        if not isinstance(ratios, (list, tuple)) or not ratios or not all(0 < float(r) <= 1 for r in ratios):
            raise ValueError(f"multi_res_ratios must be a non-empty list of ratios in (0, 1], got {ratios!r}")

    @classmethod
    def from_dict(cls, data: Optional[Mapping[str, Any]]) -> TrainConfig:
        """A config from a complete or partial mapping (missing keys take their defaults)."""
        return from_mapping(cls, data)

    def to_dict(self) -> Dict[str, Any]:
        """Plain dicts and lists, every key present (what :func:`load_config` returns)."""
        return to_plain(self)

    def to_yaml(self) -> str:
        """YAML text that :func:`load_train_config` reads back to an equal config."""
        import yaml

        return yaml.safe_dump(self.to_dict(), sort_keys=False)


#: Every key a training config may have, with its default (``TrainConfig().to_dict()``).
DEFAULT_CONFIG: Dict[str, Any] = TrainConfig().to_dict()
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


def _merge(base: Dict[str, Any], new: Mapping[str, Any], path: tuple = ()) -> Dict[str, Any]:
    """``base`` updated by ``new``: mappings merge key by key (except :data:`_REPLACE`), the rest is
    replaced.  Unknown keys are left for :func:`~dac_models._typed.from_mapping` to name."""
    out = dict(base)
    for k, v in new.items():
        kp = path + (k,)
        if isinstance(out.get(k), dict) and isinstance(v, Mapping) and kp not in _REPLACE:
            out[k] = _merge(out[k], v, kp)
        else:
            out[k] = copy.deepcopy(dict(v) if isinstance(v, Mapping) else v)
    return out


def parse_value(text: str) -> Any:
    """A ``--set KEY=VALUE`` value: YAML (``10``, ``1.0e-3``, ``[1, 2]``, ``{a: 1}``, ``null``)."""
    import yaml

    return yaml.safe_load(text)


def _set_dotted(cfg: Dict[str, Any], key: str, value: Any) -> Dict[str, Any]:
    """``cfg`` with the dotted ``key`` set to ``value``; the key's siblings are kept.

    Only the last part is replaced (or merged, for a mapping value, as a config file
    would be): ``data.train.cameras.x.size=...`` keeps ``data.train.dataset`` and
    ``data.train.kwargs``.
    """
    parts = key.split(".")
    if not all(parts):
        raise ValueError(f"config key {key!r} has an empty part")
    out = copy.deepcopy(cfg)
    cur = out
    for i, part in enumerate(parts[:-1]):
        nxt = cur.get(part)
        if nxt is None:
            nxt = cur[part] = {}
        elif not isinstance(nxt, dict):
            raise ValueError(f"cannot set {key!r}: config key {'.'.join(parts[: i + 1])!r} is {nxt!r}, not a mapping")
        cur = nxt
    merged = _merge(cur, {parts[-1]: value}, tuple(parts[:-1]))
    cur.clear()
    cur.update(merged)
    return out


def _read(config: Union[str, os.PathLike, Mapping[str, Any], TrainConfig, None]) -> Dict[str, Any]:
    import yaml

    if config is None:
        return {}
    if isinstance(config, TrainConfig):
        return config.to_dict()
    if isinstance(config, Mapping):
        return copy.deepcopy(dict(config))
    s = os.fspath(config)
    path = Path(s)
    if not path.is_file():
        path = preset_path(s)
    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"config file {str(path)!r} is not valid YAML: {' '.join(str(exc).split())}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"config file {str(path)!r} cannot be read: {exc}") from None
    if not isinstance(data, dict):
        raise ValueError(f"config file {str(path)!r} must hold a mapping, got {type(data).__name__}")
    return data


def load_train_config(config: Union[str, os.PathLike, Mapping[str, Any], TrainConfig, None] = None,
                      overrides: Optional[Mapping[str, Any]] = None) -> TrainConfig:
    """Load and validate a training config.

    Args:
        config: a preset name (:func:`list_presets`), a YAML/JSON file, a mapping, a
            :class:`TrainConfig` or ``None`` (defaults).  A file may name a preset to start from
            with ``base: <preset or path>``.
        overrides: dotted keys to set afterwards, e.g. ``{"train.steps": 10}``; a mapping value
            merges into the mapping already there, sibling keys are kept.

    Returns:
        The :class:`TrainConfig`.

    Raises:
        ValueError: an unknown key (named with its dotted path), a bad value, an unreadable file.
    """
    data = _read(config)
    base = data.pop("base", None)
    cfg = load_train_config(base).to_dict() if base is not None else TrainConfig().to_dict()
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
    return TrainConfig.from_dict(cfg)


def load_config(config: Union[str, os.PathLike, Mapping[str, Any], TrainConfig, None] = None,
                overrides: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """:func:`load_train_config` as a plain dict (every key of :data:`DEFAULT_CONFIG`).

    The dict is what ``config.yaml`` and training checkpoints hold.
    """
    return load_train_config(config, overrides).to_dict()
