"""Python's crash report (faulthandler) in every test process, put back on top after collection.

pycolmap installs glog's failure-signal handler over faulthandler's when it is imported (two camera test
modules import it). A segfault then printed only glog's C stack, to fd 2, which pytest captures during a
test: in CI an xdist worker died with "node down: Not properly terminated" and no report at all (the crash
fixed in 6df1de5 took a core file and strace to place). ``tests/conftest.py`` keeps a copy of the process's
stderr at configure time and re-enables faulthandler on it once the test modules are imported.
"""

from __future__ import annotations

import faulthandler
import os
from typing import TextIO


def stderr_copy() -> TextIO:
    """A stream on a copy of fd 2 as it is now (take it before pytest captures fd 2)."""
    return os.fdopen(os.dup(2), "w")


def enable(stream: TextIO) -> None:
    """faulthandler's handlers on top again: every thread's Python traceback to ``stream`` on a fatal signal.

    Disabled first: ``enable()`` on an enabled faulthandler (pytest enables it at start) changes only the
    file and leaves its handlers under glog's.  glog's handler is dropped (its C stack is not shown)."""
    faulthandler.disable()
    faulthandler.enable(file=stream, all_threads=True)
