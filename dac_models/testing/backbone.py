"""``check_backbone``: the contract of a backbone, as the DAC model relies on it.

A backbone takes an ImageNet-normalised ``(B, 3, H, W)`` float tensor of any size and returns a
list of feature maps, finest first; map ``i`` is ``(B, feature_info.channels[i], ceil(H / s_i),
ceil(W / s_i))`` with ``s_i = feature_info.strides[i]`` (:class:`dac_models.backbones.Backbone`
crops padded maps to that).  The head is built from ``feature_info`` alone, before any forward, so
a wrong ``feature_info`` breaks the model at its first image of an unlucky size.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Dict, Iterable, Mapping, Optional, Sequence, Tuple, Union

from . import _generic
from ._core import (
    DEFAULT_SIZES,
    CheckReport,
    Named,
    PropertySkipped,
    Size,
    Subject,
    ceil_size,
    check_options,
    checked,
    list_names,
    resolve,
    size_text,
    strides_giving,
)

if TYPE_CHECKING:
    import torch
    from torch import nn

    from ..backbones.base import FeatureInfo


class BackboneSubject(Subject):
    """A backbone under test: random normalised images in, named feature maps out."""

    kind = "backbone"

    def feature_info(self) -> FeatureInfo:
        """``feature_info`` as the DAC model reads it (:func:`dac_models.backbones.backbone_feature_info`)."""
        from ..backbones.base import backbone_feature_info as read_feature_info

        try:
            return read_feature_info(self.module)
        except (TypeError, ValueError) as exc:
            raise AssertionError(f"{exc} (the DAC model reads backbone.feature_info.channels and .strides to "
                                 "build the head)") from exc

    def inputs(self, size: Size, batch: int, seed: int, device: Any = None, **options: Any) -> Dict[str, Any]:
        import torch

        gen = torch.Generator().manual_seed(seed)
        x = torch.randn(batch, 3, *size, generator=gen).to(self.device if device is None else device)
        return {"x": x, "size": size}

    def _forward(self, module: nn.Module, inputs: Dict[str, Any]) -> Any:
        return module(inputs["x"])

    def outputs(self, raw: Any, inputs: Dict[str, Any]) -> Named:
        import torch

        if not isinstance(raw, (list, tuple)) or not all(isinstance(f, torch.Tensor) for f in raw):
            raise AssertionError(f"forward returned {type(raw).__name__} for a {size_text(inputs['size'])} input; "
                                 "the DAC model expects a list of (B, C, h, w) feature maps, finest first")
        try:
            strides = list(self.feature_info().strides)
        except AssertionError:
            strides = []
        return [(f"stage {i + 1} (stride {strides[i]})" if i < len(strides) else f"map {i + 1}", f)
                for i, f in enumerate(raw)]

    def select(self, inputs: Dict[str, Any], i: int) -> Dict[str, Any]:
        return {**inputs, "x": inputs["x"][i: i + 1]}

    def flat(self, inputs: Dict[str, Any]) -> Tuple[Tuple[Any, ...], list]:
        return (inputs["x"],), ["image"]

    def unflat(self, args: Sequence[Any], like: Dict[str, Any]) -> Dict[str, Any]:
        return {**like, "x": args[0]}


def _mismatch(i: int, channels: int, stride: int, f: torch.Tensor, size: Size) -> str:
    """'feature_info says stage 2 has 128 channels at stride 8, forward gave 96 channels at stride 8 ...'."""
    h, w = (int(v) for v in f.shape[-2:])
    eh, ew = ceil_size(size, stride)
    said = f"feature_info says stage {i + 1} has {channels} channels at stride {stride}"
    if (h, w) == (eh, ew):
        where = f"at stride {stride}"
    else:
        found = strides_giving(size, (h, w))
        if found:
            where = f"at stride {found[0]} (a {h}x{w} map; stride {stride} gives {eh}x{ew})"
        elif (h, w) == (size[0] // stride, size[1] // stride):
            where = (f"in a {h}x{w} map, floor(H/{stride}) x floor(W/{stride}); the DAC model assumes "
                     f"ceil(H/stride) x ceil(W/stride) = {eh}x{ew} (pad the input, then crop, as "
                     "dac_models.backbones.Backbone.forward does)")
        else:
            where = f"in a {h}x{w} map (stride {stride} gives {eh}x{ew}; no integer stride gives {h}x{w})"
    return f"{said}, forward gave {int(f.shape[1])} channels {where} for a {size_text(size)} input"


def factory(s: Subject) -> None:
    """The factory takes ``pretrained=False`` (``create_model(..., pretrained=...)`` passes it on) and
    builds the same architecture (the same state-dict keys and shapes)."""
    from torch import nn

    if s.rebuild is None:
        raise PropertySkipped("given an instance: no factory to call (pass the factory or the registry name)")
    try:
        built = s.rebuild(pretrained=False)
    except Exception as exc:  # noqa: BLE001
        raise AssertionError(f"factory(pretrained=False, ...) raised {type(exc).__name__}: {exc}; a backbone factory "
                             "takes pretrained= (create_model(..., pretrained=...) passes it on)") from exc
    if not isinstance(built, nn.Module):
        raise AssertionError(f"factory(pretrained=False, ...) returned {type(built).__name__}, not an nn.Module")
    want = {k: tuple(v.shape) for k, v in s.module.state_dict().items()}
    got = {k: tuple(v.shape) for k, v in built.state_dict().items()}
    if got != want:
        diff = sorted(set(want) ^ set(got)) or sorted(k for k in want if want[k] != got[k])
        raise AssertionError(f"factory(pretrained=False, ...) builds another architecture than without it "
                             f"(state-dict keys or shapes differ: {list_names(diff)})")


def feature_info(s: Subject) -> None:
    """``feature_info`` is readable, finest first, and every forward map at every size has its channels,
    the batch, ``ceil(H / stride) x ceil(W / stride)`` pixels and finite floating-point values."""
    import torch

    assert isinstance(s, BackboneSubject)
    info = s.feature_info()
    if list(info.strides) != sorted(info.strides):
        raise AssertionError(f"feature_info strides {tuple(info.strides)} are not finest first (non-decreasing); "
                             "the heads read the maps finest first")
    module = s.copy().eval()
    for size in s.sizes:
        inputs = s.inputs(size, s.batch, s.seed)
        with torch.no_grad():
            feats = s.run(module, inputs)
        if len(feats) != len(info):
            raise AssertionError(f"feature_info lists {len(info)} stages, forward returned {len(feats)} feature "
                                 f"maps for a {size_text(size)} input")
        for i, ((name, f), c, st) in enumerate(zip(feats, info.channels, info.strides)):
            if f.ndim != 4 or f.shape[0] != s.batch:
                raise AssertionError(f"{name} is {tuple(f.shape)} for a {size_text(size)} input of batch {s.batch}; "
                                     "feature maps are (B, C, h, w)")
            if f.shape[1] != c or tuple(f.shape[-2:]) != ceil_size(size, st):
                raise AssertionError(_mismatch(i, c, st, f, size))
            if not f.is_floating_point():
                raise AssertionError(f"{name} is {f.dtype} for a float32 input")
            s.check_values(name, f, f"for a {size_text(size)} input")


BackboneSubject.properties = {
    "factory": factory,
    "feature_info": feature_info,
    **_generic.COMMON,
}
BACKBONE_PROPERTIES: Tuple[str, ...] = tuple(BackboneSubject.properties)
"""The backbone properties, in the order :func:`check_backbone` runs them (names for ``only=`` / ``skip=``)."""


def _build_backbone(factory: Callable[..., Any], kw: Dict[str, Any]) -> Any:
    return factory(**kw)


def check_backbone(
    backbone: Union[nn.Module, str, Callable[..., nn.Module]],
    *,
    kwargs: Optional[Mapping[str, Any]] = None,
    tiny: bool = False,
    name: Optional[str] = None,
    sizes: Sequence[Tuple[int, int]] = DEFAULT_SIZES,
    batch: int = 2,
    only: Optional[Iterable[str]] = None,
    skip: Optional[Mapping[str, str]] = None,
    device: Any = "cpu",
    seed: int = 0,
) -> CheckReport:
    """Check that ``backbone`` keeps the backbone contract the DAC model relies on.

    The properties (:data:`BACKBONE_PROPERTIES`), each on a deep copy (``backbone`` is not changed):

    * ``factory`` (a name or a factory): ``factory(pretrained=False, **kwargs)`` builds the same
      architecture (``create_model(..., pretrained=...)`` passes ``pretrained`` on).
    * ``feature_info``: readable as the model reads it, strides finest first; at every input size of
      ``sizes`` forward returns one ``(B, channels[i], ceil(H/strides[i]), ceil(W/strides[i]))`` map per
      stage, floating point and finite (eval mode).
    * ``determinism``: two eval-mode forwards agree bitwise (CPU) and leave the state dict unchanged.
    * ``batch_independence``: in eval mode a sample's maps do not depend on the other samples of its batch.
    * ``state_dict``: ``state_dict()`` survives ``torch.save`` / ``torch.load(weights_only=True)``; loaded
      with ``strict=True`` into a fresh instance (from the factory for a name or factory; else a copy whose
      state-dict tensors were overwritten with noise) it gives bitwise the same outputs.
    * ``bf16``: under ``torch.autocast(device, dtype=torch.bfloat16)`` the maps have the float32 shapes,
      are finite and within 10% relative L2 error of float32 (last size).
    * ``gradients``: a training-mode backward through every map gives every trainable parameter a finite
      gradient.
    * ``onnx``: ``torch.onnx.export`` of the backbone alone (TorchScript; dynamo for an operator
      TorchScript lacks) runs in onnxruntime and matches torch on a second input (batch 1, last size);
      skipped, with the reason, when onnx / onnxruntime are not installed.

    Args:
        backbone: an ``nn.Module``, a registered backbone name (or ``"timm:<name>"``), or a factory
            ``factory(**kwargs) -> nn.Module``.
        kwargs: factory arguments (a name or a factory only).
        tiny: build a registered name with its entry's ``tiny_kwargs`` (``kwargs`` override them).
        name: the name failures show (default: the registry name, the factory's or the class name).
        sizes: input sizes ``(H, W)``; keep one not divisible by the largest stride.
        batch: samples per input (at least 2).
        only: property names to run (default all).
        skip: ``{property: reason}`` to leave out, each with a stated reason.
        device: where the module runs (``"cpu"``; ONNX always runs on the CPU).
        seed: seed of the random inputs and of building from a factory.

    Returns:
        The :class:`CheckReport` (properties passed, skipped with reasons, seconds each).

    Raises:
        AssertionError: one or more properties fail; the message names the backbone, each property and
            the broken promise (for example ``feature_info says stage 2 has 128 channels at stride 8,
            forward gave 96 channels at stride 8 for a 97x131 input``).
        ValueError, TypeError: bad arguments (unknown property, a skip without a reason, ...).
    """
    import torch

    sizes_, batch_, seed_ = check_options(sizes, batch, seed)
    dev = torch.device(device)

    def subject() -> BackboneSubject:
        module, label, rebuild = resolve("backbone", backbone, kwargs, tiny, name, _build_backbone, seed_)
        return BackboneSubject(module, label, rebuild, sizes_, batch_, seed_, dev)

    return checked(BackboneSubject, subject, only, skip)
