"""The model registry and its pluggy plugin manager.

Everything that can be built by name -- backbones, heads and named model configs -- is
registered into a :class:`Registry` through the single hook
:func:`dac_models.hookspecs.dac_models_register`.  The built-ins are an internal plugin
(:mod:`dac_models._builtin`) that goes through the very same path as third-party plugins,
which are discovered through the entry-point group ``dac_models``.

Loading is lazy: nothing is imported or scanned until the first ``list_*``/``create_*``
call.  ``DAC_MODELS_DISABLE_PLUGINS=1`` switches off entry-point autoload (the built-ins
still load).  A plugin that fails to import, or whose hook raises, produces a warning
naming it and is skipped; a name registered twice is a :class:`RegistryError` naming
both plugins.  After loading, ``pm.check_pending()`` rejects hook implementations that
match no hook specification (for example a misspelt hook name).
"""

from __future__ import annotations

import difflib
import importlib
import os
import threading
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple

import pluggy

from . import hookspecs

KINDS = ("backbone", "head", "model")
DISABLE_ENV = "DAC_MODELS_DISABLE_PLUGINS"
BUILTIN_PLUGINS: Tuple[str, ...] = ("dac_models._builtin",)


class RegistryError(ValueError):
    """A registration is invalid (duplicate name, bad factory, bad config)."""


class UnknownNameError(ValueError, LookupError):
    """A backbone, head or model name that nothing registered."""


class PluginLoadWarning(UserWarning):
    """A plugin could not be imported or its registration hook failed."""


@dataclass(frozen=True)
class Entry:
    """One registered item.

    Attributes:
        kind: ``"backbone"``, ``"head"`` or ``"model"``.
        name: the registered name.
        obj: the factory (backbone/head: a callable returning an ``nn.Module``) or, for a
            model, a :class:`dac_models.config.DACConfig` or a dict of its fields.
        plugin: name of the plugin that registered it.
        description: one line for listings.
        tiny_kwargs: keyword overrides that build a tiny member of the same family
            (used by the test-suite to exercise every registered name on a CPU).
        pretrained: for a model, its released weights
            (:class:`dac_models.pretrained.PretrainedCfg`, timm's ``pretrained_cfg``), or ``None``.
    """

    kind: str
    name: str
    obj: Any
    plugin: str
    description: str = ""
    tiny_kwargs: Dict[str, Any] = field(default_factory=dict)
    pretrained: Any = None


def _check_name(name: Any) -> str:
    if not isinstance(name, str) or not name or name != name.strip():
        raise RegistryError(f"name must be a non-empty string without surrounding spaces, got {name!r}")
    return name


class Registry:
    """Names -> backbone factories, head factories and model configs.

    Plugins receive an object of this class in ``dac_models_register(registry)`` and call
    :meth:`register_backbone`, :meth:`register_head` and :meth:`register_model`.
    """

    def __init__(self) -> None:
        self._entries: Dict[str, Dict[str, Entry]] = {k: {} for k in KINDS}
        self._aliases: Dict[str, Tuple[str, str]] = {}  # deprecated model name -> (new name, plugin)
        self._current_plugin = "<direct>"
        self.plugins: Dict[str, Dict[str, Any]] = {}
        self.failed_plugins: Dict[str, str] = {}

    # -- registration (called from plugins) ---------------------------------------------
    def _add(self, kind: str, name: str, obj: Any, description: str, tiny_kwargs: Optional[dict],
             pretrained: Any = None) -> None:
        name = _check_name(name)
        table = self._entries[kind]
        if name in table or (kind == "model" and name in self._aliases):
            other = table[name].plugin
            raise RegistryError(
                f"{kind} {name!r} is registered twice: by plugin {other!r} and by plugin "
                f"{self._current_plugin!r}"
            )
        if tiny_kwargs is not None and not isinstance(tiny_kwargs, dict):
            raise RegistryError(f"tiny_kwargs for {kind} {name!r} must be a dict")
        table[name] = Entry(kind, name, obj, self._current_plugin, description or "", dict(tiny_kwargs or {}),
                            pretrained)

    def register_backbone(
        self, name: str, factory: Callable[..., Any], *, description: str = "", tiny_kwargs: Optional[dict] = None
    ) -> None:
        """Register a backbone factory.

        Args:
            name: unique backbone name (for example ``"resnet101"``).
            factory: ``factory(pretrained=False, **kw) -> nn.Module`` returning a module whose
                ``forward(x)`` gives a list of feature maps and whose ``feature_info`` has
                ``channels`` and ``strides`` (see :class:`dac_models.backbones.FeatureInfo`).
            description: one line for listings.
            tiny_kwargs: keyword overrides building a tiny variant of the same family (tests).
        """
        if not callable(factory):
            raise RegistryError(f"backbone factory for {name!r} is not callable: {factory!r}")
        self._add("backbone", name, factory, description, tiny_kwargs)

    def register_head(
        self, name: str, factory: Callable[..., Any], *, description: str = "", tiny_kwargs: Optional[dict] = None
    ) -> None:
        """Register a depth-head factory.

        Args:
            name: unique head name (for example ``"idisc_erp"``).
            factory: ``factory(in_channels, in_strides, **kw) -> nn.Module`` following the head
                contract of :class:`dac_models.heads.DepthHead`.
            description: one line for listings.
            tiny_kwargs: keyword overrides giving a tiny head (tests).
        """
        if not callable(factory):
            raise RegistryError(f"head factory for {name!r} is not callable: {factory!r}")
        self._add("head", name, factory, description, tiny_kwargs)

    def register_model(self, name: str, config: Any, *, description: str = "", pretrained: Any = None) -> None:
        """Register a named model config, optionally with released weights.

        Args:
            name: unique model name: an architecture (``"dac_resnet101"``) or, with
                ``pretrained``, ``arch.tag`` (``"dac_resnet101.indoor"``).
            config: a :class:`dac_models.config.DACConfig`, a dict of its fields, or a
                zero-argument callable returning either.
            description: one line for listings.
            pretrained: a :class:`dac_models.pretrained.PretrainedCfg` naming the weights'
                files (``dac_models.load(name)`` downloads them on first use).
        """
        if not (callable(config) or isinstance(config, dict) or hasattr(config, "to_dict")):
            raise RegistryError(f"model config for {name!r} must be a DACConfig, a dict or a callable")
        if pretrained is not None:
            # duck-typed (a PretrainedCfg): the registry imports nothing of the packages it serves
            if not all(hasattr(pretrained, a) for a in ("name", "files", "hf_hub_id", "revision", "format")):
                raise RegistryError(f"pretrained for {name!r} must be a dac_models.pretrained.PretrainedCfg, "
                                    f"got {type(pretrained).__name__}")
            if pretrained.name != name:
                raise RegistryError(f"pretrained cfg named {pretrained.name!r} registered as {name!r}")
        self._add("model", name, config, description, None, pretrained)

    def register_model_alias(self, alias: str, name: str) -> None:
        """Register ``alias`` as a deprecated name of model ``name``.

        Looking the alias up warns (``FutureWarning``) and gives ``name``'s entry; aliases
        are not listed by :meth:`names`.
        """
        alias = _check_name(alias)
        if alias in self._entries["model"] or alias in self._aliases:
            raise RegistryError(f"model alias {alias!r} clashes with a registered name (plugin "
                                f"{self._current_plugin!r})")
        self._aliases[alias] = (_check_name(name), self._current_plugin)

    def resolve_alias(self, name: str) -> str:
        """``name`` itself, or -- for a deprecated alias -- the name it stands for (with a ``FutureWarning``)."""
        hit = self._aliases.get(name) if isinstance(name, str) else None
        if hit is None or name in self._entries["model"]:
            return name
        warnings.warn(f"dac_models: model name {name!r} is deprecated; use {hit[0]!r} (one name per model: "
                      "'arch.tag' for released weights)", FutureWarning, stacklevel=3)
        return hit[0]

    # -- queries ------------------------------------------------------------------------
    def names(self, kind: str) -> List[str]:
        """Sorted names registered for ``kind``."""
        return sorted(self._entries[kind])

    def get(self, kind: str, name: str) -> Entry:
        """The :class:`Entry` for ``name``; unknown names raise :class:`UnknownNameError`."""
        table = self._entries[kind]
        if name in table:
            return table[name]
        if kind == "model" and isinstance(name, str) and name in self._aliases:
            target = self.resolve_alias(name)
            if target in table:
                return table[target]
        if not isinstance(name, str):
            raise UnknownNameError(f"{kind} name must be a string, got {name!r}")
        known = sorted(table)
        close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
        hint = f" Did you mean {', '.join(repr(c) for c in close)}?" if close else ""
        extra = ""
        if kind == "backbone":
            extra = " Any timm model can also be used as 'timm:<name>'."
        raise UnknownNameError(
            f"unknown {kind} {name!r}.{hint} Registered {kind}s: {', '.join(known) or '(none)'}.{extra}"
        )

    def aliases(self) -> Dict[str, str]:
        """Deprecated model names -> the names they stand for."""
        return {a: t for a, (t, _) in self._aliases.items()}

    def entries(self, kind: str) -> List[Entry]:
        """All entries of ``kind``, sorted by name."""
        return [self._entries[kind][n] for n in self.names(kind)]


# -- plugin manager ---------------------------------------------------------------------
def make_plugin_manager() -> pluggy.PluginManager:
    """A fresh plugin manager with the ``dac_models`` hook specifications added."""
    pm = pluggy.PluginManager(hookspecs.PROJECT_NAME)
    pm.add_hookspecs(hookspecs)
    return pm


def _entry_points() -> Iterable[Any]:
    from importlib.metadata import entry_points

    return entry_points(group=hookspecs.ENTRY_POINT_GROUP)


def autoload_enabled() -> bool:
    """False when ``DAC_MODELS_DISABLE_PLUGINS`` is set to a true value (1/true/yes/on)."""
    return os.environ.get(DISABLE_ENV, "").strip().lower() not in ("1", "true", "yes", "on")


def build_registry(
    plugins: Sequence[Any] = (), *, autoload: Optional[bool] = None, builtins: bool = True
) -> Tuple[Registry, pluggy.PluginManager]:
    """Load plugins and populate a new :class:`Registry`.

    Args:
        plugins: extra plugin objects or modules to register (after the built-ins and the
            entry points), mostly for tests.
        autoload: load entry points of group ``dac_models``; default: on unless
            ``DAC_MODELS_DISABLE_PLUGINS=1``.
        builtins: register the built-in plugin.

    Returns:
        ``(registry, plugin_manager)``.

    Raises:
        pluggy.PluginValidationError: a plugin implements a hook that is not specified
            (``check_pending``).
        RegistryError: two plugins register the same name.
    """
    pm = make_plugin_manager()
    reg = Registry()
    if builtins:
        for modname in BUILTIN_PLUGINS:
            pm.register(importlib.import_module(modname), name=modname)
    if autoload is None:
        autoload = autoload_enabled()
    if autoload:
        for ep in _entry_points():
            label = f"{ep.name} ({ep.value})"
            if pm.has_plugin(ep.name) or pm.is_blocked(ep.name):
                continue
            try:
                plugin = ep.load()
            except Exception as exc:  # noqa: BLE001 - a broken plugin must not break the host
                reg.failed_plugins[ep.name] = f"{type(exc).__name__}: {exc}"
                warnings.warn(
                    f"dac_models: could not load plugin {label}: {type(exc).__name__}: {exc}",
                    PluginLoadWarning,
                    stacklevel=2,
                )
                continue
            pm.register(plugin, name=ep.name)
            dist = getattr(ep, "dist", None)
            reg.plugins[ep.name] = {"value": ep.value, "dist": getattr(dist, "name", None),
                                    "version": getattr(dist, "version", None)}
    for i, plugin in enumerate(plugins):
        pm.register(plugin, name=getattr(plugin, "__name__", None) or f"extra-plugin-{i}")
    pm.check_pending()

    # call every implementation separately so that each registration is attributed to its
    # plugin; a hook that raises is rolled back and reported, the others are kept
    impls = list(pm.hook.dac_models_register.get_hookimpls())  # registration order
    for impl in impls:
        name = impl.plugin_name
        staged = Registry()
        staged._current_plugin = name
        try:
            impl.function(registry=staged)
        except RegistryError:
            raise
        except Exception as exc:  # noqa: BLE001
            reg.failed_plugins[name] = f"{type(exc).__name__}: {exc}"
            warnings.warn(
                f"dac_models: plugin {name!r} failed in dac_models_register: {type(exc).__name__}: {exc}",
                PluginLoadWarning,
                stacklevel=2,
            )
            continue
        for kind in KINDS:
            for entry in staged._entries[kind].values():
                if entry.name in reg._entries[kind] or (kind == "model" and entry.name in reg._aliases):
                    other = reg._entries[kind][entry.name].plugin if entry.name in reg._entries[kind] else \
                        reg._aliases[entry.name][1]
                    raise RegistryError(
                        f"{kind} {entry.name!r} is registered twice: by plugin {other!r} and by plugin {name!r}"
                    )
                reg._entries[kind][entry.name] = entry
        for alias, target in staged._aliases.items():
            if alias in reg._entries["model"] or alias in reg._aliases:
                raise RegistryError(f"model alias {alias!r} of plugin {name!r} clashes with a registered name")
            reg._aliases[alias] = target
        reg.plugins.setdefault(name, {})
    return reg, pm


_LOCK = threading.Lock()
_STATE: Dict[str, Any] = {}


def get_registry() -> Registry:
    """The process-wide registry, built on first use."""
    reg = _STATE.get("registry")
    if reg is None:
        with _LOCK:
            reg = _STATE.get("registry")
            if reg is None:
                reg, pm = build_registry()
                _STATE["registry"], _STATE["pm"] = reg, pm
    return reg


def get_plugin_manager() -> pluggy.PluginManager:
    """The plugin manager behind :func:`get_registry`."""
    get_registry()
    return _STATE["pm"]


def reset_registry() -> None:
    """Forget the process-wide registry; the next use reloads all plugins."""
    with _LOCK:
        _STATE.clear()


def is_loaded() -> bool:
    """Whether the process-wide registry has been built yet."""
    return "registry" in _STATE
