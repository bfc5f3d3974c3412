"""The properties a backbone and a head share: bf16 autocast, state-dict round trip, determinism and
batch independence in eval mode, gradients, ONNX export.

Each function takes a :class:`~dac_models.testing._core.Subject` and raises ``AssertionError`` with
the broken promise (the runner prefixes the subject and the property), or
:class:`~dac_models.testing._core.PropertySkipped` when it cannot run here.
"""

from __future__ import annotations

import io
import os
import tempfile
import warnings
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Sequence, Tuple

import numpy as np

from ._core import Named, PropertySkipped, Subject, close, list_names, max_diff, size_text

if TYPE_CHECKING:
    import torch
    from torch import nn

#: relative L2 error of a bf16-autocast output against float32 that still counts as "the same" (bf16
#: keeps 8 significant bits, about 0.4% per rounding; the built-ins give 0.3-1%)
BF16_RTOL = 0.1
#: max |diff| / max |value| allowed between a sample run alone and within a batch (float32 reductions
#: in another order), and between onnxruntime and torch
BATCH_RTOL = 1e-4
ONNX_RTOL = 1e-4
ONNX_OPSET = 18


def _where(inputs: Dict[str, Any]) -> str:
    return f"for a {size_text(inputs['size'])} input"


def _diff_text(a: torch.Tensor, b: torch.Tensor) -> str:
    if a.shape != b.shape:
        return f"shape {tuple(a.shape)} against {tuple(b.shape)}"
    d, m = max_diff(a, b)
    return f"max |diff| {d:.3g}, max |value| {m:.3g}"


def state_dict(s: Subject) -> None:
    """``state_dict()`` survives ``torch.save`` / ``torch.load(weights_only=True)`` and, loaded strictly
    into a fresh instance, gives bitwise the same eval-mode outputs."""
    import torch

    module = s.copy().eval()
    try:
        buf = io.BytesIO()
        torch.save(module.state_dict(), buf)
        buf.seek(0)
        loaded = torch.load(buf, weights_only=True)
    except Exception as exc:  # noqa: BLE001
        raise AssertionError(f"state_dict() does not survive torch.save + torch.load(weights_only=True) "
                             f"(checkpoints are read that way): {type(exc).__name__}: {exc}") from exc
    fresh, how = s.fresh()
    try:
        fresh.load_state_dict(loaded, strict=True)
    except Exception as exc:  # noqa: BLE001
        raise AssertionError(f"load_state_dict(strict=True) of the saved state dict into {how} fails: "
                             f"{type(exc).__name__}: {exc}") from exc
    fresh.eval()
    inputs = s.inputs(s.sizes[0], s.batch, s.seed)
    with torch.no_grad():
        want = s.run(module, inputs)
        got = s.run(fresh, inputs, "forward of the reloaded instance")
    for (name, a), (_, b) in zip(got, want):
        if not close(a, b, 0.0):
            raise AssertionError(
                f"{how}, loaded with the saved state dict, gives a different {name} ({_diff_text(a, b)}) "
                f"{_where(inputs)}: forward uses state that state_dict() does not hold (a tensor attribute "
                "that is not a registered buffer, a buffer registered with persistent=False, a Python number)")


def determinism(s: Subject) -> None:
    """Two eval-mode forwards of one input agree bitwise (CPU; 1e-5 relative elsewhere), and an
    eval-mode forward leaves the state dict unchanged."""
    import torch

    module = s.copy().eval()
    before = {k: v.clone() for k, v in module.state_dict().items()}
    inputs = s.inputs(s.sizes[0], s.batch, s.seed)
    rtol = 0.0 if s.device.type == "cpu" else 1e-5
    with torch.no_grad():
        first = s.run(module, inputs)
        second = s.run(module, inputs, "a second forward")
    for (name, a), (_, b) in zip(second, first):
        if not close(a, b, rtol):
            raise AssertionError(
                f"two eval-mode forwards of the same input give different {name} ({_diff_text(a, b)}) "
                f"{_where(inputs)}: something random stays on in eval mode (dropout called with training=True, "
                "torch.rand / randn in forward, a module that ignores self.training)")
    after = module.state_dict()
    changed = [k for k, v in before.items() if k not in after or not torch.equal(v, after[k])]
    if changed:
        raise AssertionError(f"an eval-mode forward changed {list_names(changed)} in the state dict (statistics "
                             "updated outside training?)")


def batch_independence(s: Subject) -> None:
    """In eval mode, each sample's outputs computed alone equal its outputs within the batch."""
    import torch

    module = s.copy().eval()
    inputs = s.inputs(s.sizes[0], s.batch, s.seed)
    with torch.no_grad():
        whole = s.run(module, inputs)
        for i in (0, s.batch - 1):
            alone = s.run(module, s.select(inputs, i), f"forward of sample {i} alone")
            for (name, a), (_, b) in zip(alone, whole):
                if not close(a, b[i: i + 1], BATCH_RTOL):
                    raise AssertionError(
                        f"{name} of sample {i} computed alone differs from the same sample in a batch of "
                        f"{s.batch} ({_diff_text(a, b[i: i + 1])}) {_where(inputs)}: samples influence each "
                        "other in eval mode (batch statistics, a mean or sum over the batch dimension)")


def gradients(s: Subject) -> None:
    """A training-mode backward from every output reaches every trainable parameter (and a head's
    every feature map) with finite gradients."""
    import torch

    module = s.copy().train()
    inputs = s.inputs(s.sizes[0], s.batch, s.seed)
    targets = s.grad_inputs(inputs)
    for _, t in targets:
        t.requires_grad_(True)
    torch.manual_seed(s.seed)
    outs = s.run(module, inputs, "a training-mode forward")
    for name, t in outs:
        s.check_values(name, t.detach(), f"in training mode {_where(inputs)}")
    gen = torch.Generator().manual_seed(s.seed + 2)
    loss = sum((t.float() * torch.randn(t.shape, generator=gen).to(t.device)).mean() for _, t in outs)
    if not isinstance(loss, torch.Tensor) or not loss.requires_grad:
        raise AssertionError("the training-mode outputs do not require grad: nothing would train (forward under "
                             "torch.no_grad, or outputs detached)")
    try:
        loss.backward()
    except Exception as exc:  # noqa: BLE001
        raise AssertionError(f"backward raised {type(exc).__name__}: {exc}") from exc
    params = [(n, p) for n, p in module.named_parameters() if p.requires_grad]
    missing = [f"{n} {tuple(p.shape)}" for n, p in params if p.grad is None]
    if missing:
        raise AssertionError(
            f"{len(missing)} of {len(params)} trainable parameters get no gradient from a backward through every "
            f"output: {list_names(missing)} (unused in forward, or reached only through .detach() / .item() / "
            "no_grad): they never train, and DistributedDataParallel stops on them")
    bad = [n for n, p in params if p.grad is not None and not bool(torch.isfinite(p.grad).all())]
    if bad:
        raise AssertionError(f"non-finite gradients {_where(inputs)} in {list_names(bad)}")
    unreached = [n for n, t in targets if t.grad is None]
    if unreached:
        raise AssertionError(f"no gradient reaches {', '.join(unreached)}: the head ignores it, so the backbone "
                             "stage that makes it never trains through this head")


def bf16(s: Subject) -> None:
    """Under ``torch.autocast(<device>, dtype=torch.bfloat16)`` the module runs, and gives finite outputs
    of the float32 shapes within bf16 precision (relative L2 error <= ``BF16_RTOL``)."""
    import torch

    module = s.copy().eval()
    inputs = s.inputs(s.sizes[-1], s.batch, s.seed)
    amp_inputs, ref_inputs = s.bf16_inputs(inputs)
    with torch.no_grad():
        want = s.run(module, ref_inputs)
        with torch.autocast(device_type=s.device.type, dtype=torch.bfloat16):
            got = s.run(module, amp_inputs, f"forward under torch.autocast({s.device.type!r}, dtype=torch.bfloat16)")
    where = f"under bf16 autocast {_where(inputs)}"
    for (name, a), (_, b) in zip(got, want):
        if a.shape != b.shape:
            raise AssertionError(f"{name} is {tuple(a.shape)} {where}, {tuple(b.shape)} in float32")
        if not a.is_floating_point():
            raise AssertionError(f"{name} is {a.dtype} {where}")
        s.check_values(name, a, where)
        err = float((a.double() - b.double()).norm() / b.double().norm().clamp_min(1e-12))
        if err > BF16_RTOL:
            raise AssertionError(f"{name} {where} differs from float32 by {err:.1%} (relative L2), more than bf16 "
                                 f"rounding explains ({BF16_RTOL:.0%})")


def _export(wrapper: nn.Module, args: Tuple[Any, ...], names: List[str], path: str) -> str:
    """Export with TorchScript, falling back to dynamo for an operator TorchScript lacks (as
    :func:`dac_models.export.export_onnx` does); returns the exporter used."""
    import torch
    from torch.onnx.errors import UnsupportedOperatorError

    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")  # tracer warnings: the comparison below is the judge
        try:
            torch.onnx.export(wrapper, args, path, input_names=names, opset_version=ONNX_OPSET, dynamo=False)
            return "torchscript"
        except UnsupportedOperatorError:
            torch.onnx.export(wrapper, args, path, input_names=names, opset_version=ONNX_OPSET, dynamo=True,
                              verbose=False)
            return "dynamo"


def _flat_module(s: Subject, module: nn.Module, like: Dict[str, Any]) -> nn.Module:
    """``module`` as ``forward(*tensors) -> tuple`` of its named outputs (what an ONNX graph holds)."""
    from torch import nn

    class Flat(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.inner = module

        def forward(self, *args: Any) -> Tuple[Any, ...]:
            return tuple(t for _, t in s.outputs(s._forward(self.inner, s.unflat(args, like)), like))

    return Flat().eval()


def onnx(s: Subject) -> None:
    """``torch.onnx.export`` of the module alone (CPU, float32, batch 1, the last of ``sizes``) gives a
    graph whose onnxruntime outputs for a *second* input match torch's (nothing baked in at trace time)."""
    import torch

    try:
        import onnx as _onnx  # noqa: F401 - the exporter needs it
        import onnxruntime as ort
    except ImportError as exc:
        raise PropertySkipped(f"{exc.name} is not installed (pip install 'camgeo-dac[deploy]')") from exc
    module = s.copy().cpu().eval()
    traced = s.inputs(s.sizes[-1], 1, s.seed + 7, device="cpu", onnx=True)
    args, names = s.flat(traced)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, f"{s.kind}.onnx")
        try:
            exporter = _export(_flat_module(s, module, traced), args, names, path)
        except Exception as exc:  # noqa: BLE001
            raise AssertionError(f"torch.onnx.export of the {s.kind} alone fails {_where(traced)}: "
                                 f"{type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}") from exc
        try:
            session = ort.InferenceSession(path, providers=["CPUExecutionProvider"])
        except Exception as exc:  # noqa: BLE001
            raise AssertionError(f"onnxruntime cannot load the exported graph ({exporter}): {exc}") from exc
        probe = s.inputs(s.sizes[-1], 1, s.seed + 8, device="cpu", onnx=True)
        values = dict(zip(names, s.flat(probe)[0]))
        feed = {i.name: np.asarray(values[i.name].numpy()) for i in session.get_inputs() if i.name in values}
        got = session.run(None, feed)
    with torch.no_grad():
        want = s.run(module, probe)
    _compare_onnx(got, want, exporter, probe)


def _compare_onnx(got: Sequence[Any], want: Named, exporter: str, probe: Dict[str, Any]) -> None:
    import torch

    if len(got) != len(want):
        raise AssertionError(f"the exported graph ({exporter}) has {len(got)} outputs, torch gives {len(want)}")
    for g, (name, w) in zip(got, want):
        a = torch.from_numpy(np.asarray(g)) if not isinstance(g, torch.Tensor) else g
        if not close(a.to(w.dtype) if a.dtype != w.dtype else a, w, ONNX_RTOL):
            raise AssertionError(
                f"onnxruntime's {name} differs from torch's ({_diff_text(a.to(w.dtype), w)}) for a second "
                f"{size_text(probe['size'])} input after export ({exporter}): the trace baked something in (a "
                "value read through .item() / .numpy() / Python numbers) or an operator converts differently")



#: the properties backbones and heads share, in the order the checks run them (after their own)
COMMON: Dict[str, Callable[[Subject], None]] = {
    "determinism": determinism,
    "batch_independence": batch_independence,
    "state_dict": state_dict,
    "bf16": bf16,
    "gradients": gradients,
    "onnx": onnx,
}
