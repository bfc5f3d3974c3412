"""``check_head``: the contract of a depth head, as the DAC model relies on it.

The model builds a head as ``factory(in_channels, in_strides, **kw)`` from the backbone's
``feature_info`` and calls ``head(features, lonlat=lonlat, mask=mask)``: ``features`` the
backbone's maps (finest first, ``(B, C_i, ceil(H/s_i), ceil(W/s_i))``; bfloat16 under bf16
autocast), ``lonlat`` ``None`` or the ``(B, 2, H, W)`` float32 longitude / latitude of every input
pixel (always given to a head with ``uses_lonlat = True``; given to any head when the caller has
the geometry, as the ONNX graphs do), ``mask`` ``None`` or the ``(B, 1, H, W)`` bool validity.  The
head returns a mapping whose ``"depth"`` is a positive ``(B, 1, h, w)`` map; the model resizes it
to the input bilinearly with ``align_corners=True``, so it must cover the input at one output
stride: ``(h, w) = (ceil(H / s), ceil(W / s))``.
"""

from __future__ import annotations

from typing import (
    TYPE_CHECKING,
    Any,
    Callable,
    Dict,
    Iterable,
    List,
    Mapping,
    Optional,
    Sequence,
    Set,
    Tuple,
    Union,
)

from . import _generic
from ._core import (
    DEFAULT_SIZES,
    CheckReport,
    Named,
    Size,
    Subject,
    ceil_size,
    check_options,
    checked,
    resolve,
    size_text,
    strides_giving,
)

if TYPE_CHECKING:
    import torch
    from torch import nn

#: the feature maps a head given by registry name is built for (those of the ``tiny_cnn`` backbone)
DEFAULT_IN_CHANNELS: Tuple[int, ...] = (16, 24, 32, 48)
DEFAULT_IN_STRIDES: Tuple[int, ...] = (4, 8, 16, 32)
#: latitude of the centre of the test patches (radians, positive down): off the equator, so that a
#: head mixing up longitude and latitude, or assuming symmetry, sees it
PATCH_LATITUDE = 0.25


def _mask(kind: Optional[str], batch: int, size: Size, device: Any) -> Optional[torch.Tensor]:
    """``None``, ``"disc"`` (the inscribed ellipse of a fisheye) or ``"small"`` (a few pixels valid)."""
    import torch

    if kind is None:
        return None
    h, w = size
    m = torch.zeros(batch, 1, h, w, dtype=torch.bool)
    if kind == "disc":
        v = (torch.arange(h, dtype=torch.float64) - (h - 1) / 2) / (h / 2)
        u = (torch.arange(w, dtype=torch.float64) - (w - 1) / 2) / (w / 2)
        m[:] = (v[:, None] ** 2 + u[None, :] ** 2) <= 1.0
    else:
        r0, c0 = h // 3, w // 2
        m[..., r0: r0 + max(2, h // 10), c0: c0 + max(2, w // 10)] = True
    return m.to(device)


class HeadSubject(Subject):
    """A head under test: random feature maps, a lon/lat grid and masks in, ``depth`` out."""

    kind = "head"

    def __init__(self, *args: Any, in_channels: Tuple[int, ...], in_strides: Tuple[int, ...], erp_height: int,
                 **kw: Any) -> None:
        super().__init__(*args, **kw)
        self.in_channels = in_channels
        self.in_strides = in_strides
        self.erp_height = erp_height

    @property
    def uses_lonlat(self) -> bool:
        return bool(getattr(self.module, "uses_lonlat", False))

    def inputs(self, size: Size, batch: int, seed: int, device: Any = None, **options: Any) -> Dict[str, Any]:
        """Feature maps for an ``H x W`` input.  ``options``: ``lonlat`` (``None``, the default: given iff
        the head uses it, as the model without geometry), ``mask`` (``"disc"``, the default, ``"small"``
        or ``None``), ``onnx`` (lonlat and a disc mask, as the network graph passes them)."""
        import torch

        from ..model import centred_lonlat

        lonlat: Optional[bool] = options.get("lonlat")
        mask: Optional[str] = options.get("mask", "disc")
        onnx = bool(options.get("onnx", False))
        dev = self.device if device is None else torch.device(device)
        gen = torch.Generator().manual_seed(seed)
        feats = [torch.randn(batch, c, *ceil_size(size, s), generator=gen).to(dev)
                 for c, s in zip(self.in_channels, self.in_strides)]
        if onnx:
            lonlat, mask = True, "disc"
        grid = None
        if lonlat or (lonlat is None and self.uses_lonlat):
            grid = centred_lonlat(batch, size[0], size[1], self.erp_height).clone()
            grid[:, 1] += PATCH_LATITUDE
            grid = grid.to(dev)
        return {"features": feats, "lonlat": grid, "mask": _mask(mask, batch, size, dev), "size": size}

    def _forward(self, module: nn.Module, inputs: Dict[str, Any]) -> Any:
        return module(list(inputs["features"]), lonlat=inputs["lonlat"], mask=inputs["mask"])

    def outputs(self, raw: Any, inputs: Dict[str, Any]) -> Named:
        import torch

        where = f"for a {size_text(inputs['size'])} input"
        if not isinstance(raw, Mapping) or "depth" not in raw:
            got = f"a mapping without 'depth' (keys {list(raw)})" if isinstance(raw, Mapping) else type(raw).__name__
            raise AssertionError(f"forward returned {got} {where}; the DAC model reads out['depth']")
        d = raw["depth"]
        b = inputs["features"][0].shape[0]
        if not isinstance(d, torch.Tensor) or d.ndim != 4 or d.shape[0] != b or d.shape[1] != 1:
            shape = tuple(d.shape) if isinstance(d, torch.Tensor) else type(d).__name__
            raise AssertionError(f"out['depth'] is {shape} {where}; the DAC model expects (B, 1, h, w) = ({b}, 1, h, w)")
        return [("depth", d)]

    def check_values(self, name: str, t: torch.Tensor, where: str) -> None:
        super().check_values(name, t, where)
        if not bool((t > 0).all()):
            raise AssertionError(f"{name} has values <= 0 (min {float(t.min()):.3g}) {where}: depth is range in "
                                 "metres, positive (the model and the losses take its log)")

    def grad_inputs(self, inputs: Dict[str, Any]) -> Named:
        return [(f"feature map {i + 1} (stride {s}, {c} channels)", f)
                for i, (f, c, s) in enumerate(zip(inputs["features"], self.in_channels, self.in_strides))]

    def select(self, inputs: Dict[str, Any], i: int) -> Dict[str, Any]:
        def one(t: Any) -> Any:
            return None if t is None else t[i: i + 1]

        return {**inputs, "features": [f[i: i + 1] for f in inputs["features"]], "lonlat": one(inputs["lonlat"]),
                "mask": one(inputs["mask"])}

    def bf16_inputs(self, inputs: Dict[str, Any]) -> Tuple[Dict[str, Any], Dict[str, Any]]:
        """bfloat16 feature maps, as a backbone gives them under bf16 autocast; the float32 reference
        gets the same (rounded) values."""
        import torch

        low = [f.to(torch.bfloat16) for f in inputs["features"]]
        return {**inputs, "features": low}, {**inputs, "features": [f.float() for f in low]}

    def flat(self, inputs: Dict[str, Any]) -> Tuple[Tuple[Any, ...], List[str]]:
        names = [f"features_{i + 1}" for i in range(len(inputs["features"]))] + ["lonlat", "mask"]
        return (*inputs["features"], inputs["lonlat"], inputs["mask"]), names

    def unflat(self, args: Sequence[Any], like: Dict[str, Any]) -> Dict[str, Any]:
        n = len(self.in_channels)
        return {**like, "features": list(args[:n]), "lonlat": args[n], "mask": args[n + 1]}


def _depth(s: HeadSubject, module: nn.Module, inputs: Dict[str, Any], what: str) -> torch.Tensor:
    import torch

    with torch.no_grad():
        d = s.run(module, inputs, what)[0][1]
    s.check_values("depth", d, f"{what.replace('forward', '').strip()} for a {size_text(inputs['size'])} input")
    return d


def output(s: Subject) -> None:
    """At every size, the plain call (lonlat as the model passes it, no mask) gives a finite, positive
    ``(B, 1, h, w)`` depth with ``(h, w) = ceil((H, W) / stride)`` for one output stride at all sizes."""
    assert isinstance(s, HeadSubject)
    module = s.copy().eval()
    found: List[Tuple[Size, Tuple[int, int], Set[int]]] = []
    for size in s.sizes:
        d = _depth(s, module, s.inputs(size, s.batch, s.seed, mask=None), "forward")
        hw = (int(d.shape[-2]), int(d.shape[-1]))
        strides = set(strides_giving(size, hw))
        if not strides:
            raise AssertionError(
                f"depth is {tuple(d.shape)} for a {size_text(size)} input: no output stride s gives ceil(H/s) x "
                f"ceil(W/s) = {hw[0]}x{hw[1]}; the model resizes depth to the input (bilinear, align_corners=True), "
                "so depth must cover the input at one output stride")
        found.append((size, hw, strides))
    if not set.intersection(*(f[2] for f in found)):
        runs = "; ".join(f"{size_text(sz)} -> {hw[0]}x{hw[1]} (stride {sorted(st)})" for sz, hw, st in found)
        raise AssertionError(f"the output stride of depth changes with the input size: {runs}")


def inputs(s: Subject) -> None:
    """The head accepts ``lonlat`` and ``mask`` as the model passes them: lonlat given (to any head),
    a fisheye-like disc mask, a mask with only a few valid pixels; depth keeps its shape, finite, positive."""
    assert isinstance(s, HeadSubject)
    module = s.copy().eval()
    size = s.sizes[0]
    ref = _depth(s, module, s.inputs(size, s.batch, s.seed, mask=None), "forward")
    variants: List[Tuple[str, Dict[str, Any]]] = [("with lonlat given", dict(lonlat=True, mask=None)),
                ("with a disc-shaped bool mask", dict(mask="disc")),
                ("with a bool mask of a few valid pixels", dict(mask="small"))]
    if not s.uses_lonlat:
        variants.append(("with lonlat and a mask", dict(lonlat=True, mask="disc")))
    for what, options in variants:
        d = _depth(s, module, s.inputs(size, s.batch, s.seed, **options), f"forward {what}")
        if d.shape != ref.shape:
            raise AssertionError(f"depth is {tuple(d.shape)} {what}, {tuple(ref.shape)} without, for a "
                                 f"{size_text(size)} input")


HeadSubject.properties = {
    "output": output,
    "inputs": inputs,
    **_generic.COMMON,
}
HEAD_PROPERTIES: Tuple[str, ...] = tuple(HeadSubject.properties)
"""The head properties, in the order :func:`check_head` runs them (names for ``only=`` / ``skip=``)."""


def _feature_spec(head: Any, in_channels: Any, in_strides: Any) -> Tuple[Tuple[int, ...], Tuple[int, ...]]:
    from torch import nn

    if in_channels is None and in_strides is None:
        if isinstance(head, nn.Module):
            raise TypeError("check_head needs in_channels and in_strides for a head instance: the feature maps it "
                            "was built for")
        in_channels, in_strides = DEFAULT_IN_CHANNELS, DEFAULT_IN_STRIDES
    if in_channels is None or in_strides is None:
        raise TypeError("in_channels and in_strides go together (the backbone's feature_info)")
    try:
        ch, st = tuple(int(c) for c in in_channels), tuple(int(s) for s in in_strides)
    except (TypeError, ValueError):
        ch, st = (), ()
    if not ch or len(ch) != len(st) or min(ch + st) <= 0 or list(st) != sorted(st):
        raise ValueError(f"in_channels {in_channels!r} and in_strides {in_strides!r} must be equally long sequences "
                         "of positive ints, strides finest first")
    return ch, st


def check_head(
    head: Union[nn.Module, str, Callable[..., nn.Module]],
    in_channels: Optional[Sequence[int]] = None,
    in_strides: Optional[Sequence[int]] = None,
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
    erp_height: int = 280,
) -> CheckReport:
    """Check that ``head`` keeps the head contract the DAC model relies on.

    The properties (:data:`HEAD_PROPERTIES`), each on a deep copy (``head`` is not changed), with random
    feature maps of ``in_channels`` / ``in_strides`` for inputs of ``sizes``:

    * ``output``: ``head(features, lonlat=..., mask=None)`` returns a mapping whose ``"depth"`` is
      ``(B, 1, ceil(H/s), ceil(W/s))`` for one output stride ``s`` at every size, finite and positive.
    * ``inputs``: the same with ``lonlat`` given to any head, a disc-shaped bool ``mask`` and a mask with
      a few valid pixels (a narrow camera in a wide patch): same shape, finite, positive.
    * ``determinism``, ``batch_independence``, ``state_dict``: as for backbones (with a disc mask).
    * ``bf16``: bfloat16 feature maps (what a backbone gives under autocast) under
      ``torch.autocast(device, dtype=torch.bfloat16)``: same shape, finite, positive, within 10% relative
      L2 error of float32.
    * ``gradients``: a training-mode backward from depth gives every trainable parameter a finite gradient
      and reaches every feature map (a map the head ignores never trains its backbone stage).
    * ``onnx``: ``torch.onnx.export`` of the head alone, with lonlat and mask as the network graph passes
      them, matches torch in onnxruntime on a second input; skipped when onnx / onnxruntime are missing.

    Args:
        head: an ``nn.Module``, a registered head name, or a factory ``factory(in_channels, in_strides,
            **kwargs) -> nn.Module``.
        in_channels: channels of the feature maps, finest first (required for an instance; default for a
            name or factory: those of ``tiny_cnn``, ``(16, 24, 32, 48)``).
        in_strides: their strides (default ``(4, 8, 16, 32)``).
        kwargs: factory arguments (a name or a factory only).
        tiny: build a registered name with its entry's ``tiny_kwargs`` (``kwargs`` override them).
        name: the name failures show (default: the registry name, the factory's or the class name).
        sizes: input image sizes ``(H, W)``.
        batch: samples per input (at least 2).
        only: property names to run (default all).
        skip: ``{property: reason}`` to leave out, each with a stated reason.
        device: where the module runs (ONNX always runs on the CPU).
        seed: seed of the random inputs and of building from a factory.
        erp_height: height of the full ERP the test patches' lon/lat grid belongs to (pixels).

    Returns:
        The :class:`CheckReport`.

    Raises:
        AssertionError: one or more properties fail; the message names the head, the property and the
            broken promise.
        ValueError, TypeError: bad arguments.
    """
    import torch

    sizes_, batch_, seed_ = check_options(sizes, batch, seed)
    ch, st = _feature_spec(head, in_channels, in_strides)
    if isinstance(erp_height, bool) or not isinstance(erp_height, int) or erp_height < 2 * max(h for h, _ in sizes_):
        raise ValueError(f"erp_height must be an int of at least twice the largest input height, got {erp_height!r}")
    dev = torch.device(device)

    def build(factory: Callable[..., Any], kw: Dict[str, Any]) -> Any:
        return factory(list(ch), list(st), **kw)

    def subject() -> HeadSubject:
        module, label, rebuild = resolve("head", head, kwargs, tiny, name, build, seed_)
        return HeadSubject(module, label, rebuild, sizes_, batch_, seed_, dev, in_channels=ch, in_strides=st,
                           erp_height=erp_height)

    return checked(HeadSubject, subject, only, skip)
