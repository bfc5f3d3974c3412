"""Dataset adapter base class and the dataset registry.

An adapter is a map-style dataset: ``len(ds)`` and ``ds[i] -> Sample``.  It
indexes files once at construction (so a wrong root fails immediately, naming
the path) and reads one view per ``__getitem__``.  Adapters register under a
name with :func:`register_dataset`; :func:`create_dataset` builds one by name.
"""

from __future__ import annotations

import difflib
from pathlib import Path
from typing import Any, Callable, ClassVar, Dict, Iterator, List, Sequence, Type, TypeVar

from ..sample import Sample

__all__ = [
    "DatasetAdapter",
    "register_dataset",
    "create_dataset",
    "dataset_class",
    "list_datasets",
]

_DATASETS: Dict[str, Type[DatasetAdapter]] = {}

T = TypeVar("T", bound=Type["DatasetAdapter"])


def register_dataset(name: str) -> Callable[[T], T]:
    """Class decorator registering a :class:`DatasetAdapter` under ``name``.

    Args:
        name: registry key (lower case, e.g. ``"hm3d"``).

    Returns:
        The decorator; registering a different class under a taken name raises ``ValueError``.
    """
    if not isinstance(name, str) or not name:
        raise TypeError(f"dataset name must be a non-empty string, got {name!r}")

    def deco(cls: T) -> T:
        if name in _DATASETS and _DATASETS[name] is not cls:
            raise ValueError(f"dataset {name!r} registered twice ({_DATASETS[name]} and {cls})")
        _DATASETS[name] = cls
        return cls

    return deco


def _ensure_builtin() -> None:
    from . import _builtin  # noqa: F401  (imports every built-in adapter module)


def list_datasets() -> List[str]:
    """Names of every registered dataset adapter."""
    _ensure_builtin()
    return sorted(_DATASETS)


def dataset_class(name: str) -> Type[DatasetAdapter]:
    """The adapter class registered as ``name``; unknown names list the known ones."""
    _ensure_builtin()
    try:
        return _DATASETS[name]
    except KeyError:
        close = difflib.get_close_matches(str(name), list(_DATASETS), n=3)
        hint = f" Did you mean {' or '.join(map(repr, close))}?" if close else ""
        raise ValueError(f"unknown dataset {name!r}.{hint} Known datasets: {', '.join(sorted(_DATASETS))}") from None


def create_dataset(name: str, *args: Any, **kwargs: Any) -> DatasetAdapter:
    """Build the adapter registered as ``name`` with the given arguments.

    Example:
        >>> import camgeo
        >>> cam = camgeo.Pinhole(width=32, height=24, fx=20, fy=20, cx=15.5, cy=11.5)
        >>> ds = create_dataset("synthetic", cameras=[cam], length=4, seed=1)
        >>> len(ds), ds[0].dataset
        (4, 'synthetic-indoor')
    """
    return dataset_class(name)(*args, **kwargs)


class DatasetAdapter:
    """Base class: subclasses fill ``self.records`` and implement :meth:`load`.

    Attributes:
        name: registry name (class attribute).
        depth_cap: default depth cap in metres (class attribute; DAC's per-dataset value).
        root: the dataset root (``None`` for generated data).
        records: one entry per view (whatever :meth:`load` needs, usually paths).
    """

    name: ClassVar[str] = ""
    depth_cap: ClassVar[float] = 80.0

    root: Any
    records: Sequence[Any]

    def __len__(self) -> int:
        return len(self.records)

    def __getitem__(self, index: int) -> Sample:
        if isinstance(index, bool) or not hasattr(index, "__index__"):
            raise TypeError(f"dataset index must be an integer, got {index!r}")
        i = index.__index__()
        n = len(self.records)
        if not -n <= i < n:
            raise IndexError(f"index {i} out of range for {type(self).__name__} of length {n}")
        return self.load(self.records[i % n])

    def __iter__(self) -> Iterator[Sample]:
        for i in range(len(self)):
            yield self[i]

    def load(self, record: Any) -> Sample:
        """Read one view (subclass hook)."""
        raise NotImplementedError

    def __repr__(self) -> str:
        root = f", root={str(self.root)!r}" if getattr(self, "root", None) is not None else ""
        return f"{type(self).__name__}(n={len(self)}{root})"


def read_split_file(path: Path, root: Path) -> List[List[str]]:
    """DAC / NYU-style split file: one view per line, ``rgb_path depth_path [extra...]``.

    Paths are relative to ``root``.  Blank lines and ``#`` comments are skipped,
    lines whose depth is ``None`` too (DAC writes those for missing labels).
    """
    from ..io import DatasetFormatError, require_file

    p = require_file(path, "split file")
    rows: List[List[str]] = []
    with open(p, encoding="utf-8") as f:
        for lineno, line in enumerate(f, 1):
            line = line.strip()
            if not line or line.startswith("#"):
                continue
            parts = line.split()
            if len(parts) < 2:
                raise DatasetFormatError(
                    f"split file {str(p)!r} line {lineno}: expected 'rgb_path depth_path', got {line!r}"
                )
            if parts[1] == "None":
                continue
            rows.append(parts)
    return rows
