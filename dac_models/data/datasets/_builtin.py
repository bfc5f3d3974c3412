"""Imports every built-in dataset adapter so that the registry is complete.

The adapters import :mod:`.base` (for :func:`~.base.register_dataset`), never the other way round:
:mod:`.base` loads this module lazily (like :mod:`camgeo.cameras._builtin`).
"""

from .. import testsets  # noqa: F401  (the paper's evaluation sets)
from . import driving, folder, omnidata, synthetic  # noqa: F401
