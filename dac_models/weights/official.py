"""Run the released Depth Any Camera checkpoints (Guo et al., CVPR 2025) in our code.

The authors released four networks on Hugging Face (``yuliangguo/depth-any-camera``), each a
``.pt`` state dict beside a ``.json`` config:

- ``dac_resnet101.indoor``: ``dac_resnet101_indoor.{pt,json}``, IDiscERP, ResNet-101 + FPN;
- ``dac_swinl.indoor``: ``dac_swinl_indoor.{pt,json}``, IDiscERP, Swin-L + FPN;
- ``dac_resnet101.outdoor``: ``dac_resnet101_outdoor.{pt,json}``, IDisc, ResNet-101 + FPN;
- ``dac_swinl.outdoor``: ``dac_swinl_outdoor.{pt,json}``, IDisc, Swin-L + MSDeformAttn decoder.

:func:`load_official` reads the JSON (:mod:`dac_models.weights.official_config`, torch-free) into a :class:`~dac_models.config.DACConfig`, builds our
network with the official key layout (on the meta device, so nothing is initialised twice),
maps and checks every key and shape, and only then loads the weights with ``strict=True``;
any mismatch raises :class:`OfficialCheckpointError` naming it -- never a half-loaded
model.  ``.pt`` files are read with ``torch.load(weights_only=True)`` only.

Output scaling (the official rule): the network predicts range in the *canonical* ERP
(height ``cano_sz[0]``, DAC 1400 px); when it runs on an ERP crop resized from its
canonical size to the forward size, metric range = prediction x forward size / canonical
crop size (:func:`metric_scale_factor`).
"""

from __future__ import annotations

import os
import pathlib
import zipfile
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple, Union

import torch

from ..backbones.timm_backbone import WeightsNotFoundError
from ..config import DACConfig
from ..model import DACModel, official_to_ours_key
from .checkpoint import CheckpointError, check_finite_state, state_dict_diff
from .hub import HOME_ENV, search_dirs  # noqa: F401 - re-exported (their old home)

# the config translation and the released networks' table (torch-free), re-exported here
from .official_config import (  # noqa: F401
    _OFFICIAL_MODEL_KEYS,
    _OFFICIAL_TOP,
    _RESNET,
    _SWIN,
    PRETRAINED,
    SUPPORTED_MODELS,
    ModelNameInferredWarning,
    OfficialCheckpointError,
    OfficialConfigWarning,
    PathLike,
    PretrainedInfo,
    _by_filename,
    _choose_model_name,
    _get,
    _info,
    _leaf_keys,
    _ReleasedView,
    _warn_unknown_keys,
    config_from_official,
    infer_model_name,
    list_pretrained,
    official_config_dict,
    pretrained_config,
    read_official_config,
)
from .pretrained import HF_REPO, OFFICIAL_LICENCE, PretrainedCfg  # noqa: F401 - HF_REPO re-exported

LICENCE = OFFICIAL_LICENCE
SCALE_RULE = "metric range = prediction x forward size / canonical crop size (official pred_scale_factor)"


# keys of the official networks that our modules do not have (never used by the forward)
_UNUSED = {"pixel_encoder.fc.weight": (1000, 2048), "pixel_encoder.fc.bias": (1000,)}


# -- finding files -----------------------------------------------------------------------------
def resolve_file(name_or_path: PathLike, *, kind: str = "weights", download: Optional[bool] = None) -> str:
    """Local path of a released file, downloaded on first use (:mod:`dac_models.weights.hub`).

    ``name_or_path`` itself when it is an existing file; else a released file name
    (``dac_resnet101_indoor.pt``) or a pretrained name (``dac_resnet101.indoor``; ``kind="weights"``
    -> the ``.pt``, ``kind="config"`` -> the ``.json``), looked for in ``$DAC_MODELS_HOME`` (or
    ``~/.cache/dac_models``), then in the Hugging Face cache, then downloaded unless
    ``download=False`` or ``HF_HUB_OFFLINE`` is set.

    Raises:
        WeightsNotFoundError: not a file and not a released name.
        dac_models.weights.hub.WeightsNotCachedError: offline and not cached (names the command that fetches it).
        dac_models.weights.hub.HubError: the download failed.
    """
    from . import hub

    if kind not in ("weights", "config"):
        raise ValueError(f"kind must be 'weights' or 'config', got {kind!r}")
    s = os.fspath(name_or_path)
    if os.path.isfile(s):
        return s
    info = PRETRAINED.get(s) or _by_filename(s)
    if info is None:
        raise WeightsNotFoundError(
            f"{kind} file not found: {s!r}. Pass an existing file, or a released name "
            f"({', '.join(list_pretrained())}) or file name.")
    want = os.path.basename(s) if os.path.basename(s) in info.files else \
        (info.filename if kind == "weights" else info.config_filename)
    got = hub.fetch_pretrained(info, download=download)
    path = got.weights if want == info.filename else got.config
    if path is None:
        raise hub.WeightsNotCachedError(
            f"{info.name}: {want} is not in the Hugging Face cache ({hub.cache_dir()}) and downloading is off; "
            f"fetch it with `dac download {info.name}` (online)")
    return path


# -- the model -----------------------------------------------------------------------------------------
class OfficialDACModel(DACModel):
    """:class:`DACModel` reproducing the official inputs contract of the released networks.

    Differences from :class:`DACModel` (which the training code uses):

    * masked pixels are filled with *black* (RGB 0, ImageNet-normalised), the padding the
      official pipeline gives empty ERP regions, instead of the mean colour;
    * ERP variant (IDiscERP): the AFP attention mask is the official colour threshold
      ``image[:, :1] > min(image[:, :1])`` (per sample here; per batch upstream, identical
      at batch 1), combined with ``mask`` when given;
    * planar variant (IDisc): no attention mask (the official IDisc has none).

    ``forward`` takes the same arguments and returns the same dict as :class:`DACModel`;
    ``fill_masked=False`` leaves the image as given and uses ``mask`` for the attention only
    (the official test loaders' input, which ``dac eval --protocol dac`` rebuilds).
    """

    def forward(self, image: torch.Tensor, lonlat: Optional[torch.Tensor] = None, *, lat_range: Any = None,
                long_range: Any = None, mask: Optional[torch.Tensor] = None, output_size: Any = None,
                fill_masked: bool = True) -> Any:
        """Predict range at canonical scale (see :meth:`DACModel.forward`)."""
        if not isinstance(image, torch.Tensor) or image.ndim != 4 or image.shape[1] != 3:
            raise ValueError(f"image must be a (B, 3, H, W) tensor, got {getattr(image, 'shape', type(image))}")
        image, lonlat, mask = self._check_inputs(image, lonlat, lat_range, long_range, mask)
        erp = bool(getattr(self.head, "uses_lonlat", False))
        if mask is not None and fill_masked:
            mean = torch.tensor(self.config.image_mean, dtype=image.dtype, device=image.device).view(1, 3, 1, 1)
            std = torch.tensor(self.config.image_std, dtype=image.dtype, device=image.device).view(1, 3, 1, 1)
            image = torch.where(mask, image, (-mean / std).expand_as(image))
        head_mask = None
        if erp:
            c0 = image[:, :1]
            head_mask = c0 > c0.amin(dim=(1, 2, 3), keepdim=True)
            if mask is not None:
                head_mask = head_mask & mask
        return self._run(image, lonlat, head_mask, output_size)


def build_official_model(config: DACConfig, device: Union[str, torch.device, None] = None) -> OfficialDACModel:
    """Our network for an official config (random init, or on ``device="meta"``: no storage)."""
    if device is not None and torch.device(device).type == "meta":
        with torch.device("meta"):
            return OfficialDACModel(config)
    model = OfficialDACModel(config)
    return model.to(device) if device is not None else model


# -- state dicts ------------------------------------------------------------------------------------
def unwrap_state_dict(obj: Any, where: str = "checkpoint") -> Dict[str, torch.Tensor]:
    """The plain official state dict: unwraps ``{'model': ...}`` / ``{'state_dict': ...}``, strips ``module.``."""
    if isinstance(obj, Mapping):
        for key in ("model", "state_dict"):
            if key in obj and isinstance(obj[key], Mapping):
                obj = obj[key]
                break
    if not isinstance(obj, Mapping) or not obj:
        raise OfficialCheckpointError(f"{where}: not a state dict (got {type(obj).__name__}"
                                      f"{' (empty)' if isinstance(obj, Mapping) else ''})")
    out: Dict[str, torch.Tensor] = {}
    for k, v in obj.items():
        if not isinstance(k, str) or not isinstance(v, torch.Tensor):
            raise OfficialCheckpointError(f"{where}: not a state dict: entry {k!r} holds a {type(v).__name__}")
        k2 = k[len("module."):] if k.startswith("module.") else k
        out[k2] = v
    return out


def describe_official_layout(sd: Mapping[str, Any]) -> str:
    """A one-line guess of which official network a state dict (official keys) belongs to."""
    keys = set(sd)
    parts = []
    if "pixel_encoder.patch_embed.proj.weight" in keys:
        dim = tuple(sd["pixel_encoder.patch_embed.proj.weight"].shape)[0]
        depths = []
        for i in range(8):
            n = len({k.split(".")[4] for k in keys if k.startswith(f"pixel_encoder.layers.{i}.blocks.")})
            if not n:
                break
            depths.append(n)
        parts.append(f"Swin (embed {dim}, depths {tuple(depths)})")
    elif "pixel_encoder.layer1.0.conv1.weight" in keys:
        n3 = len({k.split(".")[2] for k in keys if k.startswith("pixel_encoder.layer3.")})
        parts.append({23: "ResNet-101", 6: "ResNet-50"}.get(n3, f"ResNet ({n3} blocks in layer3)"))
    else:
        parts.append("unknown backbone")
    parts.append("deformable-attention decoder" if "pixel_decoder.transformer.level_embed" in keys else
                 ("FPN decoder" if "pixel_decoder.layer_1.weight" in keys else "unknown decoder"))
    parts.append({"IDiscERP": "IDiscERP head (IDRs with a positional part)", "IDisc": "IDisc head (planar)",
                  None: "no iDisc head"}[infer_model_name(sd)])
    return " + ".join(parts)


def map_official_state_dict(sd: Mapping[str, torch.Tensor], model: torch.nn.Module,
                            where: str = "checkpoint") -> Dict[str, torch.Tensor]:
    """Official keys -> our keys, checked against ``model`` (every key, every shape).

    Keys our modules do not have and the forward never uses (the ResNet classifier
    ``pixel_encoder.fc.*``) are dropped after a shape check; everything else must match
    one to one.

    Raises:
        OfficialCheckpointError: missing, unexpected or mis-shaped keys; the message names
            them and what the checkpoint looks like.
    """
    ours = model.state_dict()
    mapped: Dict[str, torch.Tensor] = {}
    bad_unused = []
    for k, v in sd.items():
        if k in _UNUSED and not any(x.startswith("pixel_encoder.model.fc.") for x in ours):
            if tuple(v.shape) != _UNUSED[k]:
                bad_unused.append(f"{k}: {tuple(v.shape)} (expected {_UNUSED[k]})")
            continue
        mapped[official_to_ours_key(k)] = v
    diff = state_dict_diff(mapped, ours)
    if diff or bad_unused:
        from ..model import ours_to_official_key

        ours_official = {ours_to_official_key(k): v for k, v in ours.items()}
        msg = [f"{where} does not fit the configured network: the checkpoint looks like "
               f"[{describe_official_layout(sd)}], the config builds [{describe_official_layout(ours_official)}]."]
        msg += diff.describe("checkpoint", key=ours_to_official_key, n=5)
        if bad_unused:
            msg.append(f"unexpected shapes of unused keys ({', '.join(bad_unused)})")
        msg.append("Use the .json that was released with this .pt (or the matching pretrained name).")
        raise OfficialCheckpointError(" ".join(msg))
    return mapped


def read_checkpoint(path: PathLike) -> Dict[str, torch.Tensor]:
    """Read an official ``.pt`` with ``torch.load(weights_only=True)`` and unwrap it.

    Raises:
        OfficialCheckpointError: empty, truncated, not a PyTorch file, or containing
            pickled objects other than tensors / containers.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise WeightsNotFoundError(f"checkpoint not found: {path!r}")
    size = os.path.getsize(path)
    if size == 0:
        raise OfficialCheckpointError(f"{path}: empty file (0 bytes), not a checkpoint")
    is_zip = zipfile.is_zipfile(path)
    with open(path, "rb") as fh:
        head = fh.read(4)
    if not is_zip and head[:2] == b"PK":
        raise OfficialCheckpointError(
            f"{path}: truncated or corrupt PyTorch checkpoint ({size} bytes; its zip directory is missing). "
            "Download it again.")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True, mmap=is_zip)
    except Exception as exc:  # noqa: BLE001 - every failure becomes one clear error
        text = str(exc)
        if "Weights only load failed" in text or "weights_only" in text:
            raise OfficialCheckpointError(
                f"{path}: refuses to load with weights_only=True (it holds pickled Python objects, not only "
                f"tensors); dac_models never unpickles arbitrary objects. ({type(exc).__name__})") from None
        kind = "truncated or corrupt PyTorch checkpoint" if is_zip or head[:1] == b"\x80" else \
            "not a PyTorch checkpoint"
        raise OfficialCheckpointError(f"{path}: {kind} ({size} bytes): {type(exc).__name__}: "
                                      f"{text.splitlines()[0] if text else ''}") from None
    return unwrap_state_dict(obj, where=path)


def load_official(
    path_pt: PathLike,
    config_json: Optional[Union[PathLike, Mapping[str, Any]]] = None,
    device: Union[str, torch.device] = "cpu",
    *,
    model_name: Optional[str] = None,
) -> Tuple[OfficialDACModel, DACConfig, Dict[str, Any]]:
    """Load a released DAC checkpoint into our network.

    Args:
        path_pt: the ``.pt`` file, a released file name (``"dac_resnet101_indoor.pt"``,
            searched as :func:`resolve_file` says) or a pretrained name
            (``"dac_resnet101.indoor"``).
        config_json: the official ``.json`` (path or dict); default: the ``.json`` of the
            same stem beside the ``.pt`` (or in the search directories), else -- for a
            released file -- the built-in copy of its config (:func:`official_config_dict`).
        device: where the model goes.
        model_name: ``"IDiscERP"`` or ``"IDisc"`` for a config without ``model_name`` (the
            authors' test configs); default: the config's, else read from the checkpoint's keys.

    Returns:
        ``(model, config, meta)``: an :class:`OfficialDACModel` in eval mode (call it like
        :class:`DACModel`: ``model(image, lonlat | lat_range=, long_range=, mask=)`` ->
        ``{"depth": range at canonical scale, ...}``), its :class:`DACConfig`, and a dict
        with ``official_model``, ``cano_sz``, ``erp_height``, ``crop_size``, ``encoder``,
        ``attn_dec``, ``checkpoint``, ``config_source``, ``pretrained_name``, ``dropped_keys``,
        ``num_parameters``, ``scale_rule``, ``licence``, ``input`` (the input contract).

    Raises:
        WeightsNotFoundError: the file is not present locally.
        OfficialCheckpointError: unreadable file, unsupported config, or a checkpoint that
            does not fit the config (named keys and shapes).
    """
    pt = resolve_file(path_pt, kind="weights")
    info = _by_filename(pt) or PRETRAINED.get(os.fspath(path_pt))
    builtin = False
    if config_json is None:
        sibling = pathlib.Path(pt).with_suffix(".json")
        if sibling.is_file():
            config_json = str(sibling)
        elif info is not None:
            try:
                config_json = resolve_file(info.config_filename, kind="config")
            except FileNotFoundError:  # not cached and offline: the built-in copy
                config_json, builtin = official_config_dict(info.name), True
        else:
            raise OfficialCheckpointError(
                f"no config for {pt}: expected {sibling} (the .json released beside the .pt); pass config_json=")
    sd = read_checkpoint(pt)
    cfg, meta = config_from_official(config_json, model_name=model_name, state_dict=sd)
    if builtin and info is not None:
        meta["config_source"] = f"built-in copy of {info.config_filename}"
    model = build_official_model(cfg, "meta")
    mapped = map_official_state_dict(sd, model, where=pt)
    ours = model.state_dict()
    ready = {}
    for k, v in mapped.items():
        ref = ours[k]
        ready[k] = v.to(ref.dtype) if v.is_floating_point() and v.dtype != ref.dtype else v
    try:
        check_finite_state(ready, pt, model)
    except CheckpointError as exc:
        raise OfficialCheckpointError(str(exc)) from None
    model.load_state_dict(ready, strict=True, assign=True)
    left = [n for n, t in [*model.named_parameters(), *model.named_buffers()] if t.is_meta]
    if left:  # pragma: no cover - every persistent tensor is in the state dict
        raise OfficialCheckpointError(f"{pt}: tensors left uninitialised after loading: {left[:5]}")
    model = model.to(device).eval()
    meta.update(
        checkpoint=pt,
        dropped_keys=sorted(k for k in sd if k in _UNUSED),
        num_parameters=sum(p.numel() for p in model.parameters()),
        scale_rule=SCALE_RULE,
        licence=LICENCE,
        input=("ImageNet-normalised RGB ERP patch (B, 3, H, W) with black (RGB 0) outside the camera's field of "
               "view, plus its lonlat grid or lat_range/long_range; output range at canonical scale"),
    )
    return model, cfg, meta


def metric_scale_factor(forward_size: Sequence[int], canonical_size: Sequence[int]) -> float:
    """The official ``pred_scale_factor``: metric range = prediction x this.

    The network's prediction is range for an ERP at the canonical resolution; an ERP crop
    of ``canonical_size`` ``(H, W)`` pixels (at the canonical ``erp_height``) resized to the
    network input ``forward_size`` ``(H, W)`` scales range by the resize ratio
    (``min(fh / ch, fw / cw)``, the letterbox fit the official ``resize_for_input`` uses).

    Args:
        forward_size: ``(H, W)`` given to the network.
        canonical_size: ``(H, W)`` of the same crop at the canonical ERP resolution.
    """
    try:
        fh, fw = (float(v) for v in forward_size)
        ch, cw = (float(v) for v in canonical_size)
    except (TypeError, ValueError):
        raise ValueError("forward_size and canonical_size must be (H, W) pairs") from None
    if min(fh, fw, ch, cw) <= 0:
        raise ValueError(f"sizes must be positive, got {forward_size!r}, {canonical_size!r}")
    return min(fh / ch, fw / cw)
