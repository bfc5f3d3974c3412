"""The one bounded cache of camgeo and dac_models: an LRU keyed by cameras (or any hashable).

Cameras are immutable and hash / compare by model, size and parameters, so a camera (or a tuple
holding one) is a cache key as it is: no JSON keys, no ``id()``.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any, Callable, Dict, Hashable

__all__ = ["LRUCache"]


class LRUCache:
    """A bounded least-recently-used cache.

    Args:
        maxsize: most entries kept (``0`` disables caching: every lookup builds).

    Attributes:
        hits: lookups answered from the cache.
        builds: entries built (misses).

    Example:
        >>> c = LRUCache(2)
        >>> [c.get(k, lambda: k * 10) for k in (1, 2, 1, 3, 2)]
        [10, 20, 10, 30, 20]
        >>> c.hits, c.builds, list(c.keys())   # 2 was evicted by 3, then rebuilt
        (1, 4, [3, 2])
    """

    def __init__(self, maxsize: int = 128) -> None:
        if isinstance(maxsize, bool) or not isinstance(maxsize, int) or maxsize < 0:
            raise ValueError(f"maxsize must be a non-negative integer, got {maxsize!r}")
        self.maxsize = maxsize
        self._items: OrderedDict[Hashable, Any] = OrderedDict()
        self.hits = 0
        self.builds = 0

    def get(self, key: Hashable, build: Callable[[], Any]) -> Any:
        """The entry of ``key``, built with ``build()`` (and stored) when missing."""
        if key in self._items:
            self._items.move_to_end(key)
            self.hits += 1
            return self._items[key]
        value = build()
        self.builds += 1
        if self.maxsize:
            self._items[key] = value
            while len(self._items) > self.maxsize:
                self._items.popitem(last=False)
        return value

    def keys(self) -> Any:
        """Keys from least to most recently used."""
        return self._items.keys()

    def clear(self) -> None:
        """Drop every entry (the counters are kept)."""
        self._items.clear()

    def __len__(self) -> int:
        return len(self._items)

    def stats(self) -> Dict[str, int]:
        """``{"size", "maxsize", "hits", "builds"}``."""
        return {"size": len(self._items), "maxsize": self.maxsize, "hits": self.hits, "builds": self.builds}
