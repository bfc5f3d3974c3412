"""``Lookup``: the one name -> object table behind every registry of camgeo and dac_models.

Camera models, camera-file formats, dataset adapters, backbones, heads, model configs and CLI
subcommands are each a :class:`Lookup`: names (and aliases) to objects, each entry remembering
who registered it.  The table says, in one way everywhere:

* an unknown name -> ``"unknown camera model 'kb'. Did you mean 'kannala_brandt'? Known camera
  models: ..."`` (the error class the registry chose, a ``ValueError`` / ``LookupError``);
* a name registered twice by different objects -> an error naming both sources;
* an alias -> the name it stands for (the caller decides whether to warn).

Built-ins are loaded on the first query through ``load`` (a zero-argument callable).
:func:`lazy_exports` is the other table every package facade keeps: public name -> defining module.
"""

from __future__ import annotations

import difflib
import importlib
import sys
from typing import (
    Any,
    Callable,
    Dict,
    Generic,
    Iterator,
    List,
    Mapping,
    Optional,
    Sequence,
    Tuple,
    Type,
    TypeVar,
)

__all__ = ["Lookup", "lazy_exports"]

T = TypeVar("T")


class Lookup(Generic[T]):
    """Names -> objects of one kind.

    Args:
        kind: what the names name, singular (``"camera model"``): it is every message's subject.
        unknown_error: exception class for an unknown name (default ``ValueError``).
        clash_error: exception class for a name registered twice (default ``ValueError``).
        load: called once, before the first query, to register the built-ins.
        hint: a sentence appended to unknown-name errors (e.g. another way to name things).
        plural: the plural of ``kind`` (default ``kind + "s"``).
    """

    def __init__(self, kind: str, *, unknown_error: Type[Exception] = ValueError,
                 clash_error: Type[Exception] = ValueError, load: Optional[Callable[[], None]] = None,
                 hint: str = "", plural: Optional[str] = None) -> None:
        self.kind = kind
        self.plural = plural or f"{kind}s"
        self.unknown_error = unknown_error
        self.clash_error = clash_error
        self.hint = hint
        self._load = load
        self._loading = False
        self._entries: Dict[str, Tuple[T, str]] = {}
        self._aliases: Dict[str, Tuple[str, str]] = {}

    # ------------------------------------------------------------- adding
    def add(self, name: str, obj: T, source: str = "<direct>") -> T:
        """Register ``obj`` as ``name`` (registering the same object again is a no-op)."""
        if not isinstance(name, str) or not name:
            raise TypeError(f"{self.kind} name must be a non-empty string, got {name!r}")
        old = self._entries.get(name)
        if old is not None and old[0] is not obj:
            raise self.clash_error(f"{self.kind} {name!r} is registered twice: by {old[1]} and by {source}")
        if name in self._aliases:
            raise self.clash_error(f"{self.kind} {name!r} is registered by {source} but is already an alias "
                                   f"of {self._aliases[name][0]!r} (by {self._aliases[name][1]})")
        self._entries[name] = (obj, source)
        return obj

    def add_alias(self, alias: str, name: str, source: str = "<direct>") -> None:
        """Let ``alias`` stand for ``name`` (aliases are not listed by :meth:`names`)."""
        if not isinstance(alias, str) or not alias:
            raise TypeError(f"{self.kind} alias must be a non-empty string, got {alias!r}")
        if alias in self._entries:
            raise self.clash_error(f"{self.kind} alias {alias!r} (by {source}) clashes with the {self.kind} "
                                   f"registered by {self._entries[alias][1]}")
        old = self._aliases.get(alias)
        if old is not None and old[0] != name:
            raise self.clash_error(f"{self.kind} alias {alias!r} is registered twice: for {old[0]!r} by {old[1]} "
                                   f"and for {name!r} by {source}")
        self._aliases[alias] = (name, source)

    def remove(self, name: str) -> None:
        """Forget ``name`` (an entry or an alias); unknown names are ignored."""
        self._entries.pop(name, None)
        self._aliases.pop(name, None)

    # ------------------------------------------------------------ queries
    def _ensure(self) -> None:
        if self._load is not None and not self._loading:
            self._loading = True  # the loader's own registrations must not recurse
            try:
                self._load()
                self._load = None  # only a load that finished counts: a failed one is retried (and fails again)
            finally:
                self._loading = False

    def resolve(self, name: str) -> str:
        """``name``, or the name an alias stands for (unknown names are returned as they are)."""
        self._ensure()
        if isinstance(name, str) and name not in self._entries and name in self._aliases:
            return self._aliases[name][0]
        return name

    def is_alias(self, name: str) -> bool:
        self._ensure()
        return isinstance(name, str) and name in self._aliases and name not in self._entries

    def get(self, name: str) -> T:
        """The object registered as ``name`` (or as what the alias ``name`` stands for)."""
        target = self.resolve(name)
        hit = self._entries.get(target) if isinstance(target, str) else None
        if hit is None:
            raise self.unknown(name)
        return hit[0]

    def source(self, name: str) -> str:
        """Who registered ``name``."""
        self.get(name)
        return self._entries[self.resolve(name)][1]

    def unknown(self, name: Any) -> Exception:
        """The error for an unknown ``name``: the closest names and every known one."""
        if not isinstance(name, str):
            return self.unknown_error(f"{self.kind} name must be a string, got {name!r}")
        known = self.names()
        close = difflib.get_close_matches(name, known + sorted(self._aliases), n=3, cutoff=0.5)
        did = f" Did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
        extra = f" {self.hint}" if self.hint else ""
        return self.unknown_error(f"unknown {self.kind} {name!r}.{did} Known {self.plural}: "
                                  f"{', '.join(known) or '(none)'}.{extra}")

    def names(self) -> List[str]:
        """Sorted registered names (aliases left out)."""
        self._ensure()
        return sorted(self._entries)

    def aliases(self) -> Dict[str, str]:
        """Alias -> the name it stands for."""
        self._ensure()
        return {a: t for a, (t, _) in self._aliases.items()}

    def items(self) -> List[Tuple[str, T]]:
        """``(name, object)`` pairs, sorted by name."""
        return [(n, self._entries[n][0]) for n in self.names()]

    def __contains__(self, name: object) -> bool:
        self._ensure()
        return isinstance(name, str) and (name in self._entries or name in self._aliases)

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def __len__(self) -> int:
        return len(self.names())

    def __repr__(self) -> str:
        return f"Lookup({self.kind!r}, {len(self._entries)} entries)"


def exports_by_module(groups: Mapping[str, Sequence[str]]) -> Dict[str, str]:
    """The ``{name: module}`` table of :func:`lazy_exports` from ``{module: names}`` (a facade's
    exports grouped by the module that defines them); a name listed under two modules is an error."""
    table: Dict[str, str] = {}
    for module, names in groups.items():
        for name in names:
            if name in table:
                raise ValueError(f"{name!r} is exported from both {table[name]!r} and {module!r}")
            table[name] = module
    return table


def lazy_exports(package: str, exports: Mapping[str, str],
                 submodules: Sequence[str] = ()) -> Tuple[Callable[[str], Any], Callable[[], List[str]]]:
    """``(__getattr__, __dir__)`` of a facade package: each name of ``exports`` (name -> the module
    that defines it, relative to ``package``; a leading ``.`` climbs to the parent package, as in a
    relative import) and each of ``submodules`` is imported on first use
    and then kept as an attribute.  A package ``__init__`` then holds no logic of its own::

        __getattr__, __dir__ = lazy_exports(__name__, {"warp": "core"})
    """

    def __getattr__(name: str) -> Any:
        if name in submodules:
            value: Any = importlib.import_module(f".{name}", package)
        elif name in exports:
            value = getattr(importlib.import_module(f".{exports[name]}", package), name)  # ".x": a parent's module
        else:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> List[str]:
        return sorted(set(vars(sys.modules[package])) | set(exports) | set(submodules))

    return __getattr__, __dir__
