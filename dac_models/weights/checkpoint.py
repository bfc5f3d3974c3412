"""Every checkpoint read, write and validation of dac_models, in one place.

Two layouts, both safetensors + JSON (never a pickle):

* **Shipped / exported model**: ``NAME.safetensors`` with a sibling ``NAME.json`` holding
  ``{"format": "dac-checkpoint/1", "model_config": {...}, "sha256": ..., ...}``
  (:func:`save_model`, :func:`export_checkpoint`; the shipped default is
  ``dac_models/weights/dac_r18_synthetic.*``).
* **Training checkpoint** (``<out_dir>/checkpoints/step-XXXXXXXX/``): ``model.safetensors``
  (weights and buffers), ``ema.safetensors`` (when EMA is on), ``config.json`` (training and
  model config, step) and ``train_state.pt`` (optimiser, scheduler, grad scaler, RNG; read with
  ``weights_only=True``).  Each is written into a temporary directory that is renamed
  (``os.replace``); the text file ``checkpoints/latest`` is replaced atomically afterwards, so a
  killed run never leaves a half-written checkpoint behind ``latest``
  (:func:`write_training_checkpoint`, :func:`latest_checkpoint`).

The JSON is a :class:`~dac_models.DACConfig` dict (an unknown key is an error) or a mapping with a
``"model_config"`` entry; there, a top-level key that dac_models does not write (:data:`KNOWN_JSON_KEYS`,
plus the extra ``meta`` entries :func:`save_model` lists under ``"extra_keys"``) is ignored with a
:class:`CheckpointWarning` naming it -- a misspelt entry, as the official-config loader warns.
Weights are validated against the model the config builds (names, shapes, optional SHA-256)
before anything is loaded; :func:`state_dict_diff` is the one name/shape comparison (the
official-checkpoint reader :mod:`dac_models.weights.official` uses it too).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any, Callable, Dict, List, Mapping, NamedTuple, Optional, Tuple, Union

__all__ = [
    "CheckpointError",
    "CheckpointWarning",
    "KNOWN_JSON_KEYS",
    "DefaultWeightsMissingError",
    "DEFAULT_MODEL_NAME",
    "OUTDOOR_MODEL_NAME",
    "SHIPPED_MODELS",
    "CHECKPOINT_FORMAT",
    "shipped_model_name",
    "default_weights_path",
    "default_config_path",
    "training_command",
    "read_checkpoint_config",
    "load_model",
    "save_model",
    "export_checkpoint",
    "StateDictDiff",
    "state_dict_diff",
    "strip_module_prefix",
    "sha256_file",
    "latest_checkpoint",
    "load_checkpoint_weights",
    "write_training_checkpoint",
    "read_train_state",
    "state_dict_tensors",
    "check_finite_state",
]

PathLike = Union[str, "os.PathLike[str]"]

#: Name of the shipped default model (``dac_models/weights/<name>.safetensors`` + ``.json``).
DEFAULT_MODEL_NAME = "dac_r18_synthetic"
#: Name of the shipped outdoor model (street scenes, depth up to 80 m), package data like the default.
OUTDOOR_MODEL_NAME = "dac_outdoor_synthetic"
#: The short names of the shipped models (``dac_models.load("outdoor")``, ``--weights outdoor``) -> file stems.
SHIPPED_MODELS: Dict[str, str] = {"default": DEFAULT_MODEL_NAME, "outdoor": OUTDOOR_MODEL_NAME}
WEIGHTS_DIR = Path(__file__).resolve().parent  # the shipped files sit beside the weights modules
CHECKPOINT_FORMAT = "dac-checkpoint/1"


class CheckpointError(ValueError):
    """A checkpoint that cannot be loaded (missing, truncated, not a checkpoint, wrong variant)."""


class DefaultWeightsMissingError(CheckpointError, FileNotFoundError):
    """The shipped default weights have not been produced yet."""


class CheckpointWarning(UserWarning):
    """A checkpoint JSON holds keys dac_models does not know (ignored; named in the message)."""


#: The top-level keys dac_models writes into a checkpoint JSON (:func:`save_model`, :func:`export_checkpoint`
#: and the trainer's ``config.json``); a wrapped JSON's other keys are warned about unless it lists them
#: under ``"extra_keys"`` (what :func:`save_model` does for its extra ``meta`` entries).
KNOWN_JSON_KEYS = frozenset({"format", "model_config", "weights", "sha256", "num_tensors", "num_parameters", "step",
                             "source", "world_size", "train_config", "extra_keys"})


class StateDictDiff(NamedTuple):
    """What :func:`state_dict_diff` found; false when the two state dicts match."""

    missing: List[str]
    unexpected: List[str]
    shapes: List[Tuple[str, Tuple[int, ...], Tuple[int, ...]]]

    def __bool__(self) -> bool:
        return bool(self.missing or self.unexpected or self.shapes)

    def describe(self, source: str = "file", key: Callable[[str], str] = str, n: int = 3) -> List[str]:
        """One phrase per kind of mismatch (missing, unexpected, shapes), ``n`` examples each.

        ``source`` names where the state dict came from; ``key`` renders a key (e.g. in the authors' naming).
        """
        def few(items: List[str]) -> str:
            return ", ".join(items[:n]) + (f", ... ({len(items)} in all)" if len(items) > n else "")

        parts = []
        if self.missing:
            parts.append(f"{len(self.missing)} keys missing from the {source} "
                         f"({few([key(k) for k in sorted(self.missing)])})")
        if self.unexpected:
            parts.append(f"{len(self.unexpected)} unexpected keys ({few([key(k) for k in sorted(self.unexpected)])})")
        if self.shapes:
            shapes = [f"{key(k)}: {source} {a} vs model {b}" for k, a, b in sorted(self.shapes)]
            parts.append(f"{len(shapes)} shape mismatches ({few(shapes)})")
        return parts


def shipped_model_name(spec: Any) -> Optional[str]:
    """The file stem of a shipped model named by ``spec`` (``"default"``, ``"outdoor"`` or a stem itself),
    else ``None``."""
    if not isinstance(spec, str):
        return None
    if spec in SHIPPED_MODELS:
        return SHIPPED_MODELS[spec]
    return spec if spec in SHIPPED_MODELS.values() else None


def default_weights_path(name: str = "default") -> Path:
    """Path of shipped weights (``dac_models/weights/<stem>.safetensors``); ``name``: a key of
    :data:`SHIPPED_MODELS` or a stem (default: the default model)."""
    stem = shipped_model_name(name)
    if stem is None:
        raise ValueError(f"name must be one of {sorted(SHIPPED_MODELS)} or {sorted(SHIPPED_MODELS.values())}, "
                         f"got {name!r}")
    return WEIGHTS_DIR / f"{stem}.safetensors"


def default_config_path(name: str = "default") -> Path:
    """Path of a shipped model's JSON config (``name`` as in :func:`default_weights_path`)."""
    return default_weights_path(name).with_suffix(".json")


def training_command() -> str:
    """The commands that produce the shipped default weights."""
    return ("python -m dac_models.data.render.cache --name indoor_v1 --views 10000 --size 240 320 --vfov 45 95 "
            "--exclude-textures bricks --exclude-furniture sofa --workers 2 && "
            "dac train --config default_indoor_r18 --out-dir runs/default_indoor_r18 && "
            "dac train --config default_indoor_r18_stage2 --out-dir runs/default_indoor_r18_stage2 && "
            f"dac export runs/default_indoor_r18_stage2 --ema -o {default_weights_path()}")


def state_dict_tensors(model: Any) -> Dict[str, Any]:
    """``model.state_dict()`` detached, on the CPU and contiguous (what safetensors writes)."""
    return {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}


# ------------------------------------------------------------- model checkpoints
def _config_from_json(path: Path) -> Any:
    from ..config import DACConfig

    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise CheckpointError(f"cannot read checkpoint config {str(path)!r}: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise CheckpointError(f"checkpoint config {str(path)!r} is not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise CheckpointError(f"checkpoint config {str(path)!r} must hold a JSON object, got {type(data).__name__}")
    meta: Dict[str, Any] = {}
    if "model_config" in data:
        _warn_unknown_keys(data, path)
        meta = {k: v for k, v in data.items() if k != "model_config"}
        data = data["model_config"]
        if not isinstance(data, dict):
            raise CheckpointError(f"{str(path)!r}: 'model_config' must be a JSON object")
    if "backbone" not in data or "head" not in data:
        raise CheckpointError(
            f"{str(path)!r} is not a DAC model config: it needs 'backbone' and 'head' (a DACConfig dict) "
            f"or a 'model_config' entry; found keys {sorted(data)[:12]}"
        )
    try:
        cfg = DACConfig.from_dict(data)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(f"invalid model config in {str(path)!r}: {exc}") from exc
    return cfg, meta


def _warn_unknown_keys(data: Mapping[str, Any], path: Path) -> None:
    import warnings

    extra = data.get("extra_keys", [])
    listed = {k for k in extra if isinstance(k, str)} if isinstance(extra, list) else set()
    unknown = sorted(k for k in data if k not in KNOWN_JSON_KEYS and k not in listed)
    if unknown:
        warnings.warn(f"{str(path)!r}: ignoring unknown key(s) {unknown} of the checkpoint JSON (dac_models writes "
                      f"{sorted(KNOWN_JSON_KEYS - {'extra_keys'})}; a misspelt entry?)", CheckpointWarning, stacklevel=4)


def read_checkpoint_config(path: PathLike, ema: bool = False) -> Tuple[Any, Path, Dict[str, Any]]:
    """Locate a checkpoint's weights and config.

    Args:
        path: a checkpoint directory (``model.safetensors`` + ``config.json``), a training run
            directory (its ``checkpoints/latest``), or a ``.safetensors`` file with a sibling
            ``<stem>.json`` or ``config.json``.
        ema: use ``ema.safetensors`` of a checkpoint directory.

    Returns:
        ``(config, weights_path, meta)``: the :class:`~dac_models.DACConfig`, the weights file
        and the other entries of the JSON file (e.g. ``sha256``, ``step``).

    Raises:
        CheckpointError: nothing loadable at ``path`` (the message names the file).
    """
    p = Path(path)
    if not p.exists():
        raise CheckpointError(f"checkpoint {str(p)!r} does not exist")
    if p.is_dir():
        named = _latest_pointer(p)
        if not (p / "model.safetensors").is_file() and named is not None:
            p = named
        weights = p / ("ema.safetensors" if ema else "model.safetensors")
        if not weights.is_file():
            found = sorted(q.name for q in p.glob("*.safetensors"))
            if len(found) == 1 and not ema:
                weights = p / found[0]
            else:
                raise CheckpointError(
                    f"{str(p)!r} is not a DAC checkpoint directory: no {weights.name}"
                    + (f" (found {found})" if found else "")
                )
        cands = [weights.with_suffix(".json"), p / "config.json"]
    else:
        if p.suffix in (".pt", ".pth", ".ckpt", ".bin"):
            raise CheckpointError(
                f"{str(p)!r} is a PyTorch pickle, not a DAC safetensors checkpoint; official DAC "
                "checkpoints are read by dac_models.weights.official"
            )
        if p.suffix != ".safetensors":
            raise CheckpointError(
                f"{str(p)!r} is not a DAC checkpoint: expected a directory or a .safetensors file "
                "with a sibling .json config"
            )
        weights = p
        cands = [p.with_suffix(".json"), p.parent / "config.json"]
    cfg_path = next((c for c in cands if c.is_file()), None)
    if cfg_path is None:
        raise CheckpointError(
            f"checkpoint weights {str(weights)!r} have no config: expected {str(cands[0])!r} or {str(cands[1])!r}"
        )
    cfg, meta = _config_from_json(cfg_path)
    meta = dict(meta)
    meta["config_path"] = str(cfg_path)
    return cfg, weights, meta


def reread_checkpoint_config(path: PathLike, ema: bool = False) -> Tuple[Any, Path, Dict[str, Any]]:
    """:func:`read_checkpoint_config` of a checkpoint read before (its :class:`CheckpointWarning` is not repeated)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CheckpointWarning)
        return read_checkpoint_config(path, ema=ema)


def sha256_file(path: Path) -> str:
    """Hex SHA-256 of a file, read in 1 MiB blocks."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _read_weights(path: Path) -> Dict[str, Any]:
    try:
        from safetensors.torch import load_file
    except ImportError as exc:  # pragma: no cover - safetensors is a listed dependency
        raise ImportError("loading checkpoints needs the 'safetensors' package") from exc
    try:
        return load_file(str(path))
    except Exception as exc:  # noqa: BLE001 - safetensors raises its own error types
        raise CheckpointError(
            f"{str(path)!r} is not a readable safetensors file (truncated or not a checkpoint): {exc}"
        ) from exc


def state_dict_diff(found: Mapping[str, Any], expected: Mapping[str, Any]) -> StateDictDiff:
    """How a state dict differs from the one a model expects (the one copy of this check).

    Args:
        found: the tensors read from a file (name -> tensor).
        expected: ``model.state_dict()``.

    Returns:
        :class:`StateDictDiff`: names in ``expected`` but not ``found`` (``expected`` order),
        names in ``found`` but not ``expected`` (``found`` order), and
        ``(name, found shape, expected shape)`` for names whose shapes differ.
    """
    missing = [k for k in expected if k not in found]
    unexpected = [k for k in found if k not in expected]
    shapes = [(k, tuple(found[k].shape), tuple(expected[k].shape))
              for k in expected if k in found and tuple(found[k].shape) != tuple(expected[k].shape)]
    return StateDictDiff(missing, unexpected, shapes)


def strip_module_prefix(state: Mapping[str, Any]) -> Dict[str, Any]:
    """Drop the ``module.`` prefix that DDP / DataParallel put on every key."""
    return {(k[len("module."):] if k.startswith("module.") else k): v for k, v in state.items()}


def check_finite_state(state: Mapping[str, Any], where: str, model: Any = None) -> None:
    """Refuse weights holding NaN (anywhere) or inf (in a parameter of ``model``).

    A diverged or corrupted run must not load silently.  Buffers may hold inf on purpose
    (masks); without ``model`` only NaN is refused.

    Raises:
        CheckpointError: naming the file and the first offending tensors.
    """
    params = {n for n, _ in model.named_parameters()} if model is not None else set()
    bad = []
    for k, t in state.items():
        if not getattr(t, "is_floating_point", lambda: False)():
            continue
        ok = bool(t.isfinite().all()) if k in params else not bool(t.isnan().any())
        if not ok:
            bad.append(k)
    if bad:
        raise CheckpointError(
            f"{where}: {len(bad)} tensor(s) hold NaN or inf values (e.g. {bad[:3]}) -- a diverged or corrupted "
            "checkpoint; refusing to load it"
        )


def _validate_state(state: Mapping[str, Any], model: Any, weights: Path, cfg: Any) -> Dict[str, Any]:
    state = strip_module_prefix(state)
    diff = state_dict_diff(state, model.state_dict())
    if diff:
        parts = diff.describe("file")
        raise CheckpointError(
            f"weights {str(weights)!r} do not match model {cfg.name!r} (backbone {cfg.backbone!r}, head "
            f"{cfg.head!r}) of its config: " + "; ".join(parts) + " -- wrong variant or wrong config"
        )
    check_finite_state(state, repr(str(weights)), model)
    return state


def load_model(checkpoint: PathLike, ema: bool = False, device: Any = "cpu") -> Any:
    """Build a :class:`~dac_models.DACModel` from a checkpoint, validated, in eval mode.

    Args:
        checkpoint: see :func:`read_checkpoint_config`; ``"default"`` and ``"outdoor"`` are the
            shipped models (:data:`SHIPPED_MODELS`).
        ema: the EMA weights of a training checkpoint.
        device: Torch device of the returned model.

    Returns:
        The model with every tensor loaded (never partially).

    Raises:
        CheckpointError: missing, truncated or mismatching files (the message names the file).
        DefaultWeightsMissingError: a shipped model's files are not there.
    """
    shipped = shipped_model_name(checkpoint)
    if shipped is not None:
        checkpoint = default_weights_path(shipped)
        if not Path(checkpoint).is_file():
            how = (f"Produce it with: {training_command()}" if shipped == DEFAULT_MODEL_NAME else
                   "See dac_models/configs/outdoor_v3_r18.yaml for how it is trained")
            raise DefaultWeightsMissingError(
                f"the shipped model {shipped} is missing: {str(checkpoint)!r} does not exist. {how}  (or pass "
                "other weights, e.g. --weights PATH)"
            )
    from ..factory import create_model

    cfg, weights, meta = read_checkpoint_config(checkpoint, ema=ema)
    digest = meta.get("sha256")
    if digest is not None and sha256_file(weights) != digest:
        raise CheckpointError(f"{str(weights)!r} does not match the sha256 recorded in {meta['config_path']!r} "
                              "(truncated or replaced file)")
    state = _read_weights(weights)
    try:
        # never fetch backbone (ImageNet) weights: every tensor comes from the checkpoint
        model = create_model(cfg, pretrained=False)
    except Exception as exc:  # noqa: BLE001 - report which config failed
        raise CheckpointError(f"cannot build the model of {meta['config_path']!r}: {type(exc).__name__}: {exc}") from exc
    state = _validate_state(state, model, weights, cfg)
    model.load_state_dict(state, strict=True)
    return model.to(device).eval()


def save_model(model: Any, path: PathLike, meta: Optional[Mapping[str, Any]] = None) -> Path:
    """Write ``model`` as ``<path>.safetensors`` + ``<path>.json`` (config, SHA-256, extra meta).

    Args:
        model: a :class:`~dac_models.DACModel` (anything with ``config`` and ``state_dict``).
        path: the ``.safetensors`` file to write (the suffix is added when missing).
        meta: extra JSON entries (e.g. the training step, the source checkpoint); those outside
            :data:`KNOWN_JSON_KEYS` are listed under ``"extra_keys"``, so reading them back does not warn.

    Returns:
        The weights path.
    """
    from ..config import DACConfig

    cfg = getattr(model, "config", None)
    if not isinstance(cfg, DACConfig):
        raise TypeError("model must carry a DACConfig as .config")
    p = Path(path)
    if p.suffix != ".safetensors":
        p = p.with_name(p.name + ".safetensors")
    p.parent.mkdir(parents=True, exist_ok=True)
    tensors = state_dict_tensors(model)
    tmp = p.with_name(p.name + f".tmp{os.getpid()}")
    _save_tensors(tensors, tmp, metadata={"format": CHECKPOINT_FORMAT, "model": cfg.name})
    os.replace(tmp, p)
    doc = {"format": CHECKPOINT_FORMAT, "model_config": cfg.to_dict(), "weights": p.name, "sha256": sha256_file(p),
           "num_tensors": len(tensors), "num_parameters": int(sum(v.numel() for v in tensors.values()))}
    doc.update(dict(meta or {}))
    extra = sorted(str(k) for k in (meta or {}) if k not in KNOWN_JSON_KEYS)
    if extra:
        doc["extra_keys"] = extra
    p.with_suffix(".json").write_text(json.dumps(doc, indent=2, sort_keys=True, default=str) + "\n", encoding="utf-8")
    return p


def export_checkpoint(src: PathLike, dst: Optional[PathLike] = None, ema: bool = False) -> Path:
    """Copy a training checkpoint into the shipped format (``.safetensors`` + ``.json``).

    Args:
        src: a run directory, checkpoint directory or ``.safetensors`` file.
        dst: destination ``.safetensors`` (default: :func:`default_weights_path`).
        ema: export the EMA weights.

    Returns:
        The written weights path.
    """
    model = load_model(src, ema=ema)  # (warns about unknown JSON keys; the second read below does not)
    _, weights, meta = reread_checkpoint_config(src, ema=ema)
    keep: Dict[str, Any] = {k: meta[k] for k in ("step", "world_size") if k in meta}
    keep["source"] = str(weights)
    return save_model(model, default_weights_path() if dst is None else dst, meta=keep)


# ---------------------------------------------------------- training checkpoints
def _latest_pointer(out_dir: Path) -> Optional[Path]:
    """The directory ``<out_dir>/checkpoints/latest`` names (the one parser of that file), or ``None``."""
    ptr = out_dir / "checkpoints" / "latest"
    if not ptr.is_file():
        return None
    return out_dir / "checkpoints" / ptr.read_text(encoding="utf-8").strip()


def latest_checkpoint(out_dir: PathLike) -> Optional[Path]:
    """The checkpoint directory named by ``<out_dir>/checkpoints/latest`` (or ``None``)."""
    p = _latest_pointer(Path(out_dir))
    return p if p is not None and (p / "model.safetensors").is_file() else None


def load_checkpoint_weights(path: PathLike, ema: bool = False) -> Dict[str, Any]:
    """The weights of a checkpoint directory (or a ``.safetensors`` file) as a state dict."""
    from safetensors.torch import load_file

    p = Path(path)
    if p.is_dir():
        p = p / ("ema.safetensors" if ema else "model.safetensors")
    if not p.is_file():
        raise ValueError(f"checkpoint weights not found: {str(p)!r}")
    state = load_file(str(p))
    check_finite_state(state, repr(str(p)))
    return state


def _umask() -> int:
    """The process's umask, read without changing it where Linux shows it (``/proc/self/status``)."""
    try:
        with open("/proc/self/status", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # elsewhere: set and restore (briefly process-wide)
    os.umask(mask)
    return mask


def _save_tensors(tensors: Mapping[str, Any], path: PathLike, metadata: Optional[Dict[str, str]] = None) -> None:
    """``safetensors.torch.save_file`` with the file mode every other written file gets (``0666 & ~umask``).

    safetensors writes into a temporary file (created mode 0600) that it renames, so its files
    would otherwise be readable by their owner alone.
    """
    from safetensors.torch import save_file

    save_file(dict(tensors), str(path), metadata=metadata)
    os.chmod(path, 0o666 & ~_umask())


def _atomic_write_text(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + f".tmp{os.getpid()}")
    with open(tmp, "w", encoding="utf-8") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def write_training_checkpoint(out_dir: PathLike, step: int, model: Any, meta: Mapping[str, Any],
                              train_state: Mapping[str, Any], ema_model: Any = None, keep_last: int = 0) -> Path:
    """Write ``<out_dir>/checkpoints/step-XXXXXXXX/`` atomically and point ``latest`` at it.

    Args:
        out_dir: the run directory.
        step: the optimiser step (names the directory).
        model: the (unwrapped) model; its state dict becomes ``model.safetensors``.
        meta: the ``config.json`` document (step, training and model config, ...).
        train_state: what ``train_state.pt`` holds (optimiser, scheduler, scaler, RNG: tensors and
            plain containers only, so that it reads back with ``weights_only=True``).
        ema_model: the EMA copy (``ema.safetensors``), or ``None``.
        keep_last: keep this many ``step-*`` directories (``0``: keep all).

    Returns:
        The checkpoint directory.
    """
    import torch

    ck = Path(out_dir) / "checkpoints"
    ck.mkdir(parents=True, exist_ok=True)
    name = f"step-{int(step):08d}"
    final = ck / name
    tmp = ck / f".{name}.tmp{os.getpid()}"
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir()
    _save_tensors(state_dict_tensors(model), tmp / "model.safetensors")
    if ema_model is not None:
        _save_tensors(state_dict_tensors(ema_model), tmp / "ema.safetensors")
    (tmp / "config.json").write_text(json.dumps(dict(meta), indent=2, sort_keys=True, default=str), encoding="utf-8")
    torch.save(dict(train_state), tmp / "train_state.pt")
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
    _atomic_write_text(ck / "latest", name + "\n")
    if keep_last > 0:
        old = sorted(p for p in ck.glob("step-*") if p.is_dir() and p.name != name)
        for p in old[: max(0, len(old) - (keep_last - 1))]:
            shutil.rmtree(p, ignore_errors=True)
    return final


def read_train_state(path: PathLike) -> Dict[str, Any]:
    """``train_state.pt`` of a checkpoint directory, read with ``weights_only=True`` (never unpickles objects)."""
    import torch

    return torch.load(Path(path) / "train_state.pt", map_location="cpu", weights_only=True)
