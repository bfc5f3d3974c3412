"""What :func:`~dac_models.testing.check_backbone` and :func:`~dac_models.testing.check_head` share:
the module under test (:class:`Subject`), the argument checks, the runner and the report.

Every property works on its own deep copy of the module, so a check never changes the module it
is given (its weights, buffers, training flag), and runs inside ``torch.random.fork_rng``, so the
caller's random state is left as it was.
"""

from __future__ import annotations

import copy
import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

if TYPE_CHECKING:
    import torch
    from torch import nn

Size = Tuple[int, int]
Named = List[Tuple[str, "torch.Tensor"]]

DEFAULT_SIZES: Tuple[Size, ...] = ((64, 96), (50, 70), (97, 131))
"""Input sizes ``(H, W)`` the checks use unless told otherwise: one divisible by 32, the tiny DAC
patch (50x70) and one divisible by nothing (97x131), where ``ceil(H / stride)`` matters."""


class PropertySkipped(Exception):
    """A property that cannot run here (an optional dependency is missing); its message is the reason."""


@dataclass(frozen=True)
class CheckReport:
    """What one check ran (it raises instead of returning when a property fails).

    Attributes:
        kind: ``"backbone"`` or ``"head"``.
        name: the registry name, ``name=`` or the class name.
        passed: the properties that ran and held, in the order they ran.
        skipped: property -> reason, for those left out by ``skip=`` or unable to run here.
        seconds: property -> wall time of its run.
    """

    kind: str
    name: str
    passed: Tuple[str, ...]
    skipped: Dict[str, str]
    seconds: Dict[str, float]

    def __str__(self) -> str:
        lines = [f"{self.kind} {self.name!r}: {len(self.passed)} properties hold"]
        lines += [f"  {p}: ok ({self.seconds.get(p, 0.0):.2f} s)" for p in self.passed]
        lines += [f"  {p}: skipped ({why})" for p, why in self.skipped.items()]
        return "\n".join(lines)


def size_text(size: Size) -> str:
    """``"97x131"`` (H x W)."""
    return f"{size[0]}x{size[1]}"


def ceil_size(size: Size, stride: int) -> Size:
    """``(ceil(H / stride), ceil(W / stride))``: a feature map's size as the DAC model assumes it."""
    return (-(-size[0] // stride), -(-size[1] // stride))


def strides_giving(size: Size, hw: Sequence[int]) -> List[int]:
    """The integer strides ``s`` with ``ceil_size(size, s) == hw``."""
    target = (int(hw[0]), int(hw[1]))
    return [s for s in range(1, max(size) + 1) if ceil_size(size, s) == target]


def max_diff(a: torch.Tensor, b: torch.Tensor) -> Tuple[float, float]:
    """``(max |a - b|, max |b|)`` in float64 (NaN counts as an infinite difference)."""
    d = (a.detach().double() - b.detach().double()).abs()
    d = d.nan_to_num(nan=math.inf)
    return float(d.max()) if d.numel() else 0.0, float(b.detach().double().abs().max()) if b.numel() else 0.0


def close(a: torch.Tensor, b: torch.Tensor, rtol: float) -> bool:
    """Same shape and ``max |a - b| <= rtol * max |b| + 1e-6`` (``rtol=0``: bitwise equal)."""
    import torch

    if a.shape != b.shape:
        return False
    if rtol == 0:
        return bool(torch.equal(a, b))
    d, m = max_diff(a, b)
    return d <= rtol * m + 1e-6


def list_names(names: Sequence[str], most: int = 6) -> str:
    """``'a', 'b' and 3 more``."""
    shown = ", ".join(repr(n) for n in names[:most])
    return shown + (f" and {len(names) - most} more" if len(names) > most else "")


class Subject:
    """The module under test and how to feed it: subclassed per kind (backbone, head).

    Attributes:
        module: the module as given (never modified; properties use :meth:`copy`).
        name: the registry name, ``name=`` or the class name.
        rebuild: ``rebuild(**extra)`` builds an independent instance (from a registry name or a factory,
            with ``extra`` factory arguments on top of the check's), or ``None`` for an instance.
        sizes: input sizes ``(H, W)``; ``batch``: samples per input; ``seed``: of the random inputs.
    """

    kind = ""
    #: property name -> function(subject), in the order :func:`run_checks` runs them
    properties: Dict[str, Callable[[Subject], None]] = {}

    def __init__(self, module: nn.Module, name: str, rebuild: Optional[Callable[..., nn.Module]],
                 sizes: Tuple[Size, ...], batch: int, seed: int, device: torch.device) -> None:
        self.module = module
        self.name = name
        self.rebuild = rebuild
        self.sizes = sizes
        self.batch = batch
        self.seed = seed
        self.device = device

    @property
    def label(self) -> str:
        return f"{self.kind} {self.name!r}"

    def copy(self) -> nn.Module:
        """A deep copy on the check's device."""
        return copy.deepcopy(self.module).to(self.device)

    def fresh(self) -> Tuple[nn.Module, str]:
        """An instance that differs from :attr:`module` until a state dict is loaded, and what it is."""
        import torch

        if self.rebuild is not None:
            torch.manual_seed(self.seed + 1)
            return self.rebuild().to(self.device), "a fresh instance from the factory"
        module = self.copy()
        gen = torch.Generator().manual_seed(self.seed + 1)
        with torch.no_grad():
            for t in module.state_dict().values():
                if t.is_floating_point():
                    t.copy_(torch.randn(t.shape, generator=gen).to(t))
        return module, "a copy whose state-dict tensors were overwritten with noise"

    def call(self, module: nn.Module, inputs: Dict[str, Any], what: str = "forward") -> Any:
        """``module``'s raw output for ``inputs``; an exception becomes an AssertionError saying which call."""
        try:
            return self._forward(module, inputs)
        except Exception as exc:  # noqa: BLE001 - any failure of the module is a broken promise
            raise AssertionError(f"{what} raised {type(exc).__name__}: {exc} (for a {size_text(inputs['size'])} "
                                 "input)") from exc

    def run(self, module: nn.Module, inputs: Dict[str, Any], what: str = "forward") -> Named:
        """The named output tensors of one call (checked to be of the kind's form)."""
        return self.outputs(self.call(module, inputs, what), inputs)

    # -- per kind -------------------------------------------------------------------------
    def inputs(self, size: Size, batch: int, seed: int, device: Any = None, **options: Any) -> Dict[str, Any]:
        raise NotImplementedError

    def _forward(self, module: nn.Module, inputs: Dict[str, Any]) -> Any:
        raise NotImplementedError

    def outputs(self, raw: Any, inputs: Dict[str, Any]) -> Named:
        raise NotImplementedError

    def check_values(self, name: str, t: torch.Tensor, where: str) -> None:
        """Finite values (heads: and positive); raise AssertionError naming ``name`` and ``where``."""
        import torch

        if not bool(torch.isfinite(t).all()):
            raise AssertionError(f"{name} has non-finite values {where}")

    def grad_inputs(self, inputs: Dict[str, Any]) -> Named:
        """Input tensors the gradient must reach (a head's feature maps)."""
        return []

    def select(self, inputs: Dict[str, Any], i: int) -> Dict[str, Any]:
        """Sample ``i`` of a batch, as a batch of one."""
        raise NotImplementedError

    def bf16_inputs(self, inputs: Dict[str, Any]) -> Tuple[Dict[str, Any], Dict[str, Any]]:
        """``(inputs under autocast, the same values in float32 for the reference run)``."""
        return inputs, inputs

    def flat(self, inputs: Dict[str, Any]) -> Tuple[Tuple[Any, ...], List[str]]:
        """The inputs as a tuple of tensors and their names (the ONNX graph's inputs)."""
        raise NotImplementedError

    def unflat(self, args: Sequence[Any], like: Dict[str, Any]) -> Dict[str, Any]:
        """Inverse of :meth:`flat` (``like`` gives the rest: size, options)."""
        raise NotImplementedError


def check_options(sizes: Any, batch: Any, seed: Any) -> Tuple[Tuple[Size, ...], int, int]:
    """Validated ``sizes``, ``batch``, ``seed`` (ValueError/TypeError naming the argument)."""
    try:
        out = tuple((int(h), int(w)) for h, w in sizes)
        ok = all(float(h) == hh and float(w) == ww for (h, w), (hh, ww) in zip(sizes, out))
    except (TypeError, ValueError):
        ok, out = False, ()
    if not ok or not out or any(h < 8 or w < 8 for h, w in out):
        raise ValueError(f"sizes must be a non-empty sequence of (H, W) integer pairs, each at least 8, got {sizes!r}")
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 2:
        raise ValueError(f"batch must be an integer >= 2 (batch independence and training-mode batch norm need two "
                         f"samples), got {batch!r}")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise TypeError(f"seed must be an int, got {seed!r}")
    return out, batch, seed


def select_properties(table: Mapping[str, Any], kind: str, only: Optional[Iterable[str]],
                      skip: Optional[Mapping[str, str]]) -> Tuple[List[str], Dict[str, str]]:
    """``(properties to run, skipped: property -> reason)``; unknown names are ValueErrors listing the known."""
    known = list(table)

    def unknown(arg: str, names: Iterable[str]) -> None:
        bad = [n for n in names if n not in table]
        if bad:
            raise ValueError(f"{arg}: unknown {kind} properties {bad}; the properties are {known}")

    skipped: Dict[str, str] = {}
    if skip is not None:
        if not isinstance(skip, Mapping):
            raise TypeError(f"skip must be a mapping property -> reason, got {type(skip).__name__}")
        unknown("skip", skip)
        for prop, why in skip.items():
            if not isinstance(why, str) or not why.strip():
                raise ValueError(f"skip[{prop!r}] must state a reason (a non-empty string), got {why!r}")
            skipped[prop] = why.strip()
    chosen = known
    if only is not None:
        only = [only] if isinstance(only, str) else list(only)
        unknown("only", only)
        chosen = [p for p in known if p in only]
    return [p for p in chosen if p not in skipped], {p: w for p, w in skipped.items() if p in chosen}


#: properties that compare two runs' outputs: they fail too when the outputs are random
_COMPARES_OUTPUTS = ("batch_independence", "state_dict", "bf16", "onnx")


def run_checks(subject: Subject, run: List[str], skipped: Dict[str, str]) -> CheckReport:
    """Run ``run`` on ``subject``; one AssertionError lists every broken property, else the report."""
    passed: List[str] = []
    failures: List[Tuple[str, str, BaseException]] = []
    seconds: Dict[str, float] = {}
    skipped = dict(skipped)
    for prop in run:
        t0 = time.perf_counter()
        try:
            subject.properties[prop](subject)
        except PropertySkipped as exc:
            skipped[prop] = str(exc)
        except AssertionError as exc:
            note = ""
            if prop in _COMPARES_OUTPUTS and any(f[0] == "determinism" for f in failures):
                note = " (likely a consequence of [determinism]: the outputs are random)"
            failures.append((prop, str(exc) + note, exc))
        except Exception as exc:  # noqa: BLE001 - reported as the property's failure
            failures.append((prop, f"the check raised {type(exc).__name__}: {exc}", exc))
        else:
            passed.append(prop)
        seconds[prop] = time.perf_counter() - t0
    # the first failure's exception is chained: its traceback shows where in the module it broke
    if len(failures) == 1:
        raise AssertionError(f"{subject.label} [{failures[0][0]}]: {failures[0][1]}") from failures[0][2]
    if failures:
        lines = [f"{subject.label} breaks {len(failures)} of {len(failures) + len(passed)} properties "
                 f"(held: {', '.join(passed) or 'none'}):"]
        lines += [f"  [{p}] {msg}" for p, msg, _ in failures]
        raise AssertionError("\n".join(lines)) from failures[0][2]
    return CheckReport(subject.kind, subject.name, tuple(passed), skipped, seconds)


def checked(kind: type[Subject], subject_of: Callable[[], Subject], only: Optional[Iterable[str]],
            skip: Optional[Mapping[str, str]]) -> CheckReport:
    """Check ``only`` / ``skip`` against ``kind.properties``, build the subject and run the chosen
    properties with the caller's random state kept."""
    import torch

    run, skipped = select_properties(kind.properties, kind.kind, only, skip)
    with torch.random.fork_rng(devices=[]):
        return run_checks(subject_of(), run, skipped)


def resolve(kind: str, obj: Any, kwargs: Optional[Mapping[str, Any]], tiny: bool, name: Optional[str],
            build: Callable[[Callable[..., Any], Dict[str, Any]], Any], seed: int
            ) -> Tuple[Any, str, Optional[Callable[[], Any]]]:
    """``(module, name, rebuild)`` from an instance, a registry name or a factory.

    ``build(factory, kwargs)`` calls a factory of this kind.  A registry name uses the entry's
    ``tiny_kwargs`` when ``tiny`` (``kwargs`` override them); an instance takes no ``kwargs``.
    """
    import torch
    from torch import nn

    if name is not None and (not isinstance(name, str) or not name):
        raise TypeError(f"name must be a non-empty string, got {name!r}")
    if kwargs is not None and not isinstance(kwargs, Mapping):
        raise TypeError(f"kwargs must be a mapping of factory arguments, got {type(kwargs).__name__}")
    kw = dict(kwargs or {})
    if isinstance(obj, nn.Module):
        if kwargs or tiny:
            raise TypeError(f"kwargs= and tiny= build a {kind} from a registry name or a factory; "
                            f"got an instance of {type(obj).__name__}")
        return obj, name or type(obj).__name__, None
    if isinstance(obj, str):
        factory, label = _registry_factory(kind, obj, kw, tiny)
    elif callable(obj):
        if tiny:
            raise TypeError(f"tiny=True reads a registry entry's tiny_kwargs; pass the factory's arguments as "
                            f"kwargs= for {getattr(obj, '__name__', obj)!r}")
        factory, label = obj, getattr(obj, "__name__", type(obj).__name__)
    else:
        raise TypeError(f"{kind} must be an nn.Module, a registered {kind} name or a factory, "
                        f"got {type(obj).__name__}")

    def rebuild(**extra: Any) -> Any:
        return build(factory, {**kw, **extra})

    torch.manual_seed(seed)
    module = rebuild()
    if not isinstance(module, nn.Module):
        raise TypeError(f"the {kind} factory for {name or label!r} returned {type(module).__name__}, not an nn.Module")
    return module, name or label, rebuild


def _registry_factory(kind: str, obj: str, kw: Dict[str, Any], tiny: bool) -> Tuple[Callable[..., Any], str]:
    """The factory of registry entry ``obj`` (``kw`` gains the entry's tiny kwargs under ``tiny``)."""
    from ..registry import get_registry

    if kind == "backbone" and obj.startswith("timm:"):
        if tiny:
            raise ValueError(f"tiny=True: {obj!r} is not a registry entry and has no tiny_kwargs")
        from ..model import create_backbone_from

        def timm_factory(**k: Any) -> Any:
            return create_backbone_from(obj, **k)

        return timm_factory, obj
    entry = get_registry().get(kind, obj)
    if tiny:
        for k, v in entry.tiny_kwargs.items():
            kw.setdefault(k, v)
    return entry.obj, obj
