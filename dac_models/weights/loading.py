"""One way to turn a name or a path into a trained model: :func:`load`.

``dac_models.load(spec)`` is what :class:`~dac_models.infer.DepthAnyCamera`, every ``dac``
command and the evaluation use.  ``spec`` is one of

* ``"default"`` -- the shipped default model (:func:`dac_models.weights.checkpoint.default_weights_path`),
  ``"outdoor"`` -- the shipped outdoor model (street scenes; both names also by their file stems,
  :data:`~dac_models.weights.checkpoint.SHIPPED_MODELS`); a name wins over a folder of that name
  (give ``./outdoor`` for the folder);
* a released ``arch.tag`` name (``"dac_resnet101.indoor"``, ``dac_models.list_pretrained()``):
  its files are fetched from the Hugging Face hub on first use, into the standard hub cache
  (:mod:`dac_models.weights.hub`);
* a checkpoint directory (training run or ``step-*`` directory) or a ``.safetensors`` file with
  its ``.json`` (:func:`dac_models.weights.checkpoint.load_model`);
* an official ``.pt`` state dict with its ``.json`` beside it (:func:`dac_models.weights.official.load_official`);
* an ``nn.Module``, returned as it is.

Every model returned carries ``model.load_info``, a :class:`LoadInfo` saying what was loaded
from where (files, hub revision, SHA-256).  Architectures without weights (``"dac_tiny"``) are
built untrained by :func:`dac_models.create_model`, never by ``load``.
"""

from __future__ import annotations

import difflib
import os
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

from .checkpoint import CheckpointError

__all__ = ["load", "LoadInfo", "ModelNotFoundError"]


class ModelNotFoundError(CheckpointError, FileNotFoundError):
    """``spec`` names no file, checkpoint or released model (the message says what would)."""


@dataclass(frozen=True)
class LoadInfo:
    """What :func:`load` loaded.

    Attributes:
        spec: what was asked for.
        kind: ``"default"`` (a shipped model: the default or the outdoor one), ``"pretrained"``,
            ``"checkpoint"``, ``"official"`` or ``"module"``.
        name: the model config's name.
        weights: path of the weights file read (``None`` for a module).
        config: path (or description) of the config read.
        pretrained: the ``arch.tag`` name for released weights.
        repo: Hugging Face repository the files came from.
        revision: the hub commit of the files (``None`` when not from the hub).
        sha256: ``{file name: hex digest}`` of the files checked against the hub.
        notes: remarks made while loading (e.g. which official class was chosen).
    """

    spec: str
    kind: str
    name: str
    weights: Optional[str] = None
    config: Optional[str] = None
    pretrained: Optional[str] = None
    repo: Optional[str] = None
    revision: Optional[str] = None
    sha256: Dict[str, str] = field(default_factory=dict)
    notes: Tuple[str, ...] = ()

    def to_dict(self) -> Dict[str, Any]:
        """JSON-ready (prediction sidecars, ``dac eval`` reports)."""
        d = asdict(self)
        d["notes"] = list(self.notes)
        return d


def _attach(model: Any, info: LoadInfo) -> Any:
    object.__setattr__(model, "load_info", info)  # a plain attribute (nn.Module.__setattr__ would too)
    return model


def _load_official(spec: str, pt: str, config: Any, device: Any, model_name: Optional[str],
                   kind: str = "official", **extra: Any) -> Any:
    from .official import ModelNameInferredWarning, load_official

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", ModelNameInferredWarning)
        model, cfg, meta = load_official(pt, config, device, model_name=model_name)
    notes = []
    for w in caught:
        if issubclass(w.category, ModelNameInferredWarning):
            notes.append(str(w.message))
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)  # pass every warning on
    info = LoadInfo(spec=spec, kind=kind, name=cfg.name, weights=str(meta["checkpoint"]),
                    config=str(meta["config_source"]), notes=tuple(notes), **extra)
    return _attach(model, info)


def _load_checkpoint(spec: str, path: Any, ema: bool, device: Any, kind: str = "checkpoint", **extra: Any) -> Any:
    from .checkpoint import load_model, reread_checkpoint_config

    model = load_model(path, ema=ema, device=device)
    if kind == "default":
        from .checkpoint import default_config_path, default_weights_path

        weights, cfg_path = str(default_weights_path(path)), str(default_config_path(path))
    else:
        _, w, meta = reread_checkpoint_config(path, ema=ema)
        weights, cfg_path = str(w), str(meta.get("config_path"))
    return _attach(model, LoadInfo(spec=spec, kind=kind, name=model.config.name, weights=weights,
                                   config=cfg_path, **extra))


def _from_path(spec: str, p: Path, *, config: Any, ema: bool, device: Any, model_name: Optional[str]) -> Any:
    if p.is_file() and p.suffix in (".pt", ".pth"):
        return _load_official(spec, str(p), config, device, model_name)
    if p.is_file() and p.suffix == ".json":  # the config of a pair: load the weights beside it
        for suffix in (".safetensors", ".pt", ".pth"):
            if p.with_suffix(suffix).is_file():
                return _from_path(spec, p.with_suffix(suffix), config=config or (str(p) if suffix != ".safetensors"
                                                                                 else None),
                                  ema=ema, device=device, model_name=model_name)
        raise ModelNotFoundError(f"{spec!r} is a config without weights beside it (expected "
                                 f"{p.with_suffix('.safetensors').name} or {p.with_suffix('.pt').name})")
    return _load_checkpoint(spec, p, ema, device)


def _from_pretrained(spec: str, name: str, *, ema: bool, device: Any, model_name: Optional[str],
                     download: Optional[bool]) -> Any:
    from .hub import fetch_pretrained
    from .pretrained import get_pretrained_cfg

    pcfg = get_pretrained_cfg(name)
    got = fetch_pretrained(pcfg, download=download)
    extra = dict(pretrained=name, repo=got.repo, revision=got.revision, sha256=dict(got.sha256))
    if pcfg.format == "official":
        return _load_official(spec, got.weights, got.config, device, model_name, kind="pretrained", **extra)
    return _load_checkpoint(spec, got.weights, ema, device, kind="pretrained", **extra)


def _not_found(spec: str, reg: Any) -> ModelNotFoundError:
    from .checkpoint import SHIPPED_MODELS
    from .pretrained import list_pretrained

    known = [*SHIPPED_MODELS, *list_pretrained()]
    if spec in reg.names("model"):
        return ModelNotFoundError(
            f"{spec!r} is an architecture without released weights: dac_models.create_model({spec!r}) builds it "
            f"untrained; for trained weights give a checkpoint path or one of: {', '.join(known)}")
    close = difflib.get_close_matches(spec, known, n=3, cutoff=0.6)
    hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
    return ModelNotFoundError(
        f"no model {spec!r}: not an existing file or directory, and not a released name.{hint} Give a checkpoint "
        f"directory, a .safetensors file with its .json, an official .pt beside its .json, or one of: "
        f"{', '.join(known)}")


def load(
    spec: Any = "default",
    *,
    device: Any = "cpu",
    ema: bool = False,
    config: Any = None,
    model_name: Optional[str] = None,
    download: Optional[bool] = None,
) -> Any:
    """A trained model from a name or a path, validated, in eval mode.

    Args:
        spec: ``"default"``, ``"outdoor"``, a released ``arch.tag`` name, a checkpoint directory or
            ``.safetensors`` file, an official ``.pt`` (or the ``.json`` of a pair), or an
            ``nn.Module`` (returned unchanged).
        device: Torch device of the model.
        ema: the EMA weights of a training checkpoint.
        config: the official ``.json`` (path or dict) of a ``.pt`` whose config is elsewhere.
        model_name: ``"IDiscERP"`` / ``"IDisc"`` for an official config without ``model_name``
            (the authors' test configs); default: read from the checkpoint's keys, with a
            warning saying which.
        download: fetch missing released files from the hub; default: yes unless
            ``HF_HUB_OFFLINE`` is set. ``False``: the local cache only.

    Returns:
        The model (``nn.Module`` with a ``DACConfig`` as ``.config``) with ``.load_info``
        (:class:`LoadInfo`).

    Raises:
        ModelNotFoundError: nothing to load under ``spec`` (the message lists the names
            that would work), or released files not cached while offline.
        CheckpointError: a file that is not a loadable checkpoint (the message names it).
    """
    import torch

    if isinstance(spec, torch.nn.Module):
        if getattr(spec, "load_info", None) is None:
            cfg = getattr(spec, "config", None)
            _attach(spec, LoadInfo(spec=f"<{type(spec).__name__}>", kind="module",
                                   name=str(getattr(cfg, "name", type(spec).__name__))))
        return spec
    if not isinstance(spec, (str, os.PathLike)):
        raise TypeError(f"spec must be a name, a path or an nn.Module, got {type(spec).__name__}")
    s = os.fspath(spec)
    from .checkpoint import shipped_model_name

    if shipped_model_name(s) is not None:
        if s != "default" and Path(s).exists():
            warnings.warn(f"{s!r} is the name of a shipped model and also a path here: loading the shipped model; "
                          f"give ./{s} for the path", UserWarning, stacklevel=2)
        return _load_checkpoint(s, s, ema, device, kind="default")
    p = Path(s).expanduser()
    if p.exists():
        return _from_path(s, p, config=config, ema=ema, device=device, model_name=model_name)
    from ..registry import get_registry

    reg = get_registry()
    name = reg.resolve_alias(s)
    if name in reg.names("model") and reg.get("model", name).pretrained is not None:
        return _from_pretrained(s, name, ema=ema, device=device, model_name=model_name, download=download)
    raise _not_found(name, reg)
