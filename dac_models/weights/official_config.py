"""The authors' DAC configs and the released networks' table, without torch.

:func:`config_from_official` reads an official JSON config (the ``.json`` released beside
each ``.pt``, or the authors' ``configs/train|test/**.json``) into a
:class:`~dac_models.config.DACConfig`; :data:`PRETRAINED` lists the released networks (a view
of the registry) and :func:`official_config_dict` gives a released network's config when its
``.json`` is not at hand.  :mod:`dac_models.weights.official` loads the weights into our modules and
re-exports every name here.
"""

from __future__ import annotations

import json
import os
import warnings
from typing import Any, Dict, Iterator, List, Mapping, Optional, Tuple, Union

from ..config import DACConfig
from .pretrained import PretrainedCfg
from .pretrained import list_pretrained as _list_pretrained

PathLike = Union[str, os.PathLike]

SUPPORTED_MODELS = ("IDiscERP", "IDisc")


class OfficialCheckpointError(ValueError):
    """An official checkpoint or config cannot be used as given (the message says why)."""


# -- the released networks -------------------------------------------------------------------
#: One released DAC checkpoint: the registry's pretrained info (kept under its old name).
PretrainedInfo = PretrainedCfg


class _ReleasedView(Mapping):
    """``name -> PretrainedCfg`` of the registered official-format releases (read from the registry)."""

    def _table(self) -> Dict[str, PretrainedCfg]:
        from ..registry import get_registry

        return {e.name: e.pretrained for e in get_registry().entries("model")
                if e.pretrained is not None and e.pretrained.format == "official"}

    def __getitem__(self, name: str) -> PretrainedCfg:
        return self._table()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._table())

    def __len__(self) -> int:
        return len(self._table())

    def __repr__(self) -> str:
        return f"PRETRAINED({sorted(self._table())})"


#: The released networks in the authors' format, ``arch.tag -> PretrainedCfg`` (a view of the registry).
PRETRAINED: Mapping[str, PretrainedCfg] = _ReleasedView()

# official encoder name -> (our backbone, backbone kwargs, channels)
_SWIN = {
    "swin_tiny": (96, (2, 2, 6, 2), (3, 6, 12, 24)),
    "swin_small": (96, (2, 2, 18, 2), (3, 6, 12, 24)),
    "swin_base": (128, (2, 2, 18, 2), (4, 8, 16, 32)),
    "swin_large_22k": (192, (2, 2, 18, 2), (6, 12, 24, 48)),
}
_RESNET = {"resnet50": "resnet50", "resnet101": "resnet101"}


def list_pretrained() -> List[str]:
    """Names of the released checkpoints in the authors' format (``arch.tag``)."""
    return _list_pretrained("official")


def official_config_dict(name: str) -> Dict[str, Any]:
    """The official JSON config (``model_name``, ``cano_sz``, ``data``, ``model``) of a released network.

    Written from the official training configs (``configs/train/hm3d+taskonomy+hypersim/*_dac_*`` and
    ``configs/train/ddad+lyft/*_dac_*``); used when the ``.json`` file is not at hand.
    """
    info = _info(name)
    swin = info.encoder.startswith("swin")
    return {
        "model_name": info.official_model,
        "cano_sz": [1400, 2800],
        "data": {"crop_size": list(info.crop_size), "erp_height": 1400},
        "model": {
            "num_heads": 1, "attn_dec": info.attn_dec, "activation": "gelu", "expansion": 4, "output_dim": 1,
            "isd": {"latent_dim": 128, "num_resolutions": 3, "depths": 2},
            "pixel_decoder": {"heads": 4, "depths": 6 if info.attn_dec else 4, "hidden_dim": 256,
                              "anchor_points": 8 if info.attn_dec else 4},
            "pixel_encoder": {"img_size": [500, 700], "name": info.encoder, **({"pretrained": True} if swin else {})},
            "afp": {"context_low_resolutions_skip": 1, "depths": 2, "latent_dim": 128, "num_latents": 32},
        },
    }


def pretrained_config(name: str) -> DACConfig:
    """The :class:`DACConfig` of a released network (what the registry lists under ``name``)."""
    cfg, _ = config_from_official(official_config_dict(name), name=name)
    return cfg


def _info(name: str) -> PretrainedInfo:
    if name not in PRETRAINED:
        import difflib

        close = difflib.get_close_matches(str(name), list(PRETRAINED), n=2)
        hint = f" Did you mean {close}?" if close else ""
        raise ValueError(f"unknown pretrained DAC model {name!r}.{hint} Known: {', '.join(list_pretrained())}")
    return PRETRAINED[name]


def _by_filename(path: PathLike) -> Optional[PretrainedInfo]:
    base = os.path.basename(os.fspath(path))
    for info in PRETRAINED.values():
        if base in (info.filename, info.config_filename):
            return info
    return None


# -- the config JSON -------------------------------------------------------------------------------
class OfficialConfigWarning(UserWarning):
    """An official config holds a key that no released DAC config has (it is ignored)."""


#: Sections of the official JSON configs (``configs/train|test/**.json`` and the released ``.json``).
_OFFICIAL_TOP = {"model_name", "cano_sz", "data", "generic", "model", "training"}
#: Every ``model.*`` setting of the official configs (the network); dac_models reads a subset
#: (see :func:`config_from_official`), the rest does not change the network it builds.
_OFFICIAL_MODEL_KEYS = {
    "num_heads", "attn_dec", "activation", "expansion", "output_dim", "use_normals", "dummy",
    "pixel_encoder.name", "pixel_encoder.img_size", "pixel_encoder.pretrained", "pixel_encoder.lr_dedicated",
    "pixel_decoder.hidden_dim", "pixel_decoder.heads", "pixel_decoder.depths", "pixel_decoder.anchor_points",
    "pixel_decoder.output_channels",
    "afp.num_latents", "afp.latent_dim", "afp.depths", "afp.context_low_resolutions_skip", "afp.top_k_ratio",
    "isd.num_resolutions", "isd.latent_dim", "isd.depths", "isd.output_dim", "isd.competition", "isd.baseline",
}


def _leaf_keys(d: Mapping[str, Any], prefix: str = "") -> List[str]:
    out: List[str] = []
    for k, v in d.items():
        out += _leaf_keys(v, f"{prefix}{k}.") if isinstance(v, Mapping) else [f"{prefix}{k}"]
    return out


def _warn_unknown_keys(data: Mapping[str, Any], where: str) -> List[str]:
    """Warn (:class:`OfficialConfigWarning`) about keys no official config has; returns them."""
    import warnings

    unknown = sorted(k for k in data if k not in _OFFICIAL_TOP)
    model = data.get("model")
    if isinstance(model, Mapping):
        unknown += sorted(f"model.{k}" for k in _leaf_keys(model) if k not in _OFFICIAL_MODEL_KEYS)
    if unknown:
        warnings.warn(f"{where}: ignoring unknown key(s) {unknown} of the official config (no released DAC "
                      "config has them; a misspelt network setting?)", OfficialConfigWarning, stacklevel=3)
    return unknown


def _get(d: Mapping[str, Any], path: str, where: str) -> Any:
    cur: Any = d
    for part in path.split("."):
        if not isinstance(cur, Mapping) or part not in cur:
            raise OfficialCheckpointError(f"{where}: missing key {path!r} in the official config")
        cur = cur[part]
    return cur


def read_official_config(config: Union[PathLike, Mapping[str, Any]]) -> Tuple[Dict[str, Any], str]:
    """The official config as a dict, and a label of where it came from."""
    if isinstance(config, Mapping):
        return dict(config), "<dict>"
    path = os.fspath(config)
    if not os.path.isfile(path):
        raise OfficialCheckpointError(f"config JSON not found: {path!r}")
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise OfficialCheckpointError(f"{path}: not a JSON config ({exc})") from None
    if not isinstance(data, dict):
        raise OfficialCheckpointError(f"{path}: the config must be a JSON object, got {type(data).__name__}")
    return data, path


class ModelNameInferredWarning(UserWarning):
    """An official config had no ``model_name``; the message says which class was chosen and why."""


def infer_model_name(state_dict: Mapping[str, Any]) -> Optional[str]:
    """``"IDiscERP"`` or ``"IDisc"`` from an official state dict's keys, ``None`` when it shows neither.

    The ERP head's learned queries (``afp.mu_1``) carry a positional part after their features
    (wider than ``afp.cross_attn_1_d1.to_q``'s output); the planar head's do not.
    """
    mu = state_dict.get("afp.mu_1")
    q = state_dict.get("afp.cross_attn_1_d1.to_q.weight")
    if mu is None or q is None or len(tuple(mu.shape)) < 1 or len(tuple(q.shape)) < 1:
        return None
    return "IDiscERP" if tuple(mu.shape)[-1] > tuple(q.shape)[0] else "IDisc"


def _choose_model_name(data: Mapping[str, Any], where: str, model_name: Optional[str],
                       state_dict: Optional[Mapping[str, Any]]) -> Tuple[str, str]:
    """The official class and where it came from (argument, config, checkpoint keys)."""
    if model_name is not None:
        return str(model_name), "model_name argument"
    if data.get("model_name") is not None:
        return str(data["model_name"]), "config"
    guess = infer_model_name(state_dict) if state_dict is not None else None
    if guess is None:
        hint = " and the checkpoint's keys show no iDisc head" if state_dict is not None else ""
        raise OfficialCheckpointError(
            f"{where}: no top-level 'model_name' (the authors' test configs have none){hint}; pass "
            f"model_name='IDiscERP' (indoor DAC) or 'IDisc' (outdoor DAC), one of {SUPPORTED_MODELS}")
    why = ("afp.mu_1 has a positional part: spherical-PE head" if guess == "IDiscERP" else
           "afp.mu_1 has no positional part: planar head")
    warnings.warn(f"{where}: no 'model_name' in the config; chose {guess} from the checkpoint's keys ({why}); "
                  "pass model_name= to choose yourself", ModelNameInferredWarning, stacklevel=4)
    return guess, "checkpoint keys"


def config_from_official(
    config: Union[PathLike, Mapping[str, Any]], *, name: Optional[str] = None, model_name: Optional[str] = None,
    state_dict: Optional[Mapping[str, Any]] = None,
) -> Tuple[DACConfig, Dict[str, Any]]:
    """Read an official DAC config (the ``.json`` beside a checkpoint) into our model config.

    Reads the top-level ``model_name`` (``IDiscERP`` -> head ``idisc_erp``, ``IDisc`` ->
    ``idisc``) and ``cano_sz`` (``[H, W]`` of the canonical ERP; ``data.cano_sz`` is also
    accepted; default 1400), the training crop ``data.crop_size`` / ``data.train_crop`` when
    present, and the network settings under ``model`` (``pixel_encoder.name``,
    ``pixel_decoder.{hidden_dim,heads,depths,anchor_points}``, ``attn_dec``,
    ``afp.{depths,latent_dim,num_latents,context_low_resolutions_skip}``,
    ``isd.{num_resolutions,depths}``, ``num_heads``, ``expansion``, ``activation``,
    ``output_dim``).

    The authors' test configs (``configs/test/*.json``) have no ``model_name``: then
    ``model_name=`` decides, else the class is read from ``state_dict``'s keys
    (:func:`infer_model_name`) with a :class:`ModelNameInferredWarning` saying which.

    Args:
        config: path of the JSON file, or its parsed dict.
        name: config name to give (default: the released name when the settings match
            one, else ``"official"``).
        model_name: ``"IDiscERP"`` or ``"IDisc"``; overrides the config's.
        state_dict: the official state dict (official keys), to infer a missing ``model_name``.

    Returns:
        ``(DACConfig, meta)``; ``meta`` holds ``official_model``, ``model_name_source``
        (``"config"``, ``"model_name argument"`` or ``"checkpoint keys"``), ``cano_sz``,
        ``erp_height``, ``crop_size``, ``encoder``, ``attn_dec``, ``config_source``.

    Raises:
        OfficialCheckpointError: missing keys, an unsupported model or setting.
    """
    data, where = read_official_config(config)
    _warn_unknown_keys(data, where)
    model_name, name_source = _choose_model_name(data, where, model_name, state_dict)
    if model_name not in SUPPORTED_MODELS:
        raise OfficialCheckpointError(
            f"{where}: model_name {model_name!r} is not supported (supported: {SUPPORTED_MODELS}; the CNNDepth and "
            "IDiscEqui baselines are not implemented)")
    m = _get(data, "model", where)
    encoder = _get(m, "pixel_encoder.name", where)
    hidden = int(_get(m, "pixel_decoder.hidden_dim", where))
    attn_dec = bool(_get(m, "attn_dec", where))
    backbone, backbone_kwargs, head_kwargs = _network(m, encoder, hidden, attn_dec, where)
    raw_data = data.get("data")
    d: Mapping[str, Any] = raw_data if isinstance(raw_data, Mapping) else {}
    cano = _canonical_size(data, d, where)
    match = None
    for info in PRETRAINED.values():
        if info.official_model == model_name and info.encoder == encoder and info.attn_dec == attn_dec:
            match = info
    crop = d.get("crop_size", d.get("train_crop"))
    if crop is None:
        crop = match.crop_size if match else (500, 700)
    depth_range = match.depth_range if match else (0.01, 80.0)
    cfg = DACConfig(
        name=name or (match.name if match else "official"),
        backbone=backbone,
        head="idisc_erp" if model_name == "IDiscERP" else "idisc",
        backbone_kwargs=backbone_kwargs,
        head_kwargs=head_kwargs,
        erp_height=cano[0],
        patch_size=(int(crop[0]), int(crop[1])),
        depth_range=depth_range,
        depth_semantics="range",
        training_cameras=match.training_data if match else (),
        description=(match.description if match else f"official {model_name} ({encoder})")
        + (f" -- weights: dac_models.load({match.name!r})" if match else ""),
    )
    meta = dict(official_model=model_name, model_name_source=name_source, cano_sz=cano, erp_height=cano[0], crop_size=list(cfg.patch_size),
                encoder=encoder, attn_dec=attn_dec, config_source=where,
                pretrained_name=match.name if match else None)
    return cfg, meta


def _network(m: Mapping[str, Any], encoder: Any, hidden: int, attn_dec: bool,
             where: str) -> Tuple[str, Dict[str, Any], Dict[str, Any]]:
    """``(backbone, backbone_kwargs, head_kwargs)`` of the official ``model`` section."""
    if int(m.get("output_dim", 1)) != 1:
        raise OfficialCheckpointError(f"{where}: output_dim {m.get('output_dim')} (normals) is not supported; need 1")
    afp = _get(m, "afp", where)
    if afp.get("top_k_ratio") is not None and float(afp["top_k_ratio"]) < 1:
        raise OfficialCheckpointError(f"{where}: afp.top_k_ratio attention is not supported")
    if encoder in _RESNET:
        backbone, backbone_kwargs, n_levels = _RESNET[encoder], {}, 4
    elif encoder in _SWIN:
        dim, depths, heads = _SWIN[encoder]
        backbone = "swin_large_22k"
        backbone_kwargs = {} if encoder == "swin_large_22k" else {"embed_dim": dim, "depths": list(depths),
                                                                   "num_heads": list(heads)}
        n_levels = 4
    else:
        raise OfficialCheckpointError(
            f"{where}: pixel_encoder.name {encoder!r} is not supported (supported: "
            f"{sorted([*_RESNET, *_SWIN])})")
    n_res = int(_get(m, "isd.num_resolutions", where))
    skip = int(_get(afp, "context_low_resolutions_skip", where))
    if n_levels - skip != n_res:
        raise OfficialCheckpointError(
            f"{where}: afp uses {n_levels - skip} resolutions (4 - context_low_resolutions_skip) but "
            f"isd.num_resolutions is {n_res}; the official network requires them equal")
    head_kwargs: Dict[str, Any] = dict(
        hidden_dim=hidden,
        latent_dim=int(_get(afp, "latent_dim", where)),
        num_latents=int(_get(afp, "num_latents", where)),
        num_heads=int(_get(m, "num_heads", where)),
        expansion=int(_get(m, "expansion", where)),
        activation=str(_get(m, "activation", where)),
        afp_depth=int(_get(afp, "depths", where)),
        isd_depth=int(_get(m, "isd.depths", where)),
        num_resolutions=n_res,
        pe_feats=32,
    )
    if attn_dec:
        head_kwargs.update(pixel_decoder="defattn", decoder_depth=int(_get(m, "pixel_decoder.depths", where)),
                           decoder_heads=int(_get(m, "pixel_decoder.heads", where)),
                           decoder_points=int(_get(m, "pixel_decoder.anchor_points", where)))
    return backbone, backbone_kwargs, head_kwargs


def _canonical_size(data: Mapping[str, Any], d: Mapping[str, Any], where: str) -> List[int]:
    """``[H, W]`` of the canonical ERP: ``cano_sz`` (top level or under ``data``), else ``data.erp_height``."""
    cano = data.get("cano_sz", d.get("cano_sz"))
    if cano is None:
        cano = [int(d.get("erp_height", 1400)), 2 * int(d.get("erp_height", 1400))]
    try:
        cano = [int(cano[0]), int(cano[1])]
    except (TypeError, ValueError, IndexError):
        raise OfficialCheckpointError(f"{where}: cano_sz must be [H, W], got {cano!r}") from None
    if cano[0] <= 0:
        raise OfficialCheckpointError(f"{where}: cano_sz must be positive, got {cano!r}")
    return cano
