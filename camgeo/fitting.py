"""``camgeo.fitting`` is :mod:`camgeo.calib.fitting`: this name stays importable, and binds the same module
object (an attribute set or patched on one is set on both)."""

import sys
from typing import TYPE_CHECKING

from .calib import fitting as _module

if TYPE_CHECKING:  # what type checkers and editors see here: the module's public names
    from .calib.fitting import *  # noqa: F403

sys.modules[__name__] = _module
