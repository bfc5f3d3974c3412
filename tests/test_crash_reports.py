"""A segfault in a test process prints Python's traceback even after pycolmap has been imported
(tests/crash_reports.py, used by tests/conftest.py)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

_SEGFAULT = """
import ctypes, sys
import pycolmap  # installs glog's failure handler over faulthandler's
if sys.argv[1] == "restored":
    import crash_reports
    crash_reports.enable(crash_reports.stderr_copy())
ctypes.string_at(0)
"""


def _crash(mode: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(Path(__file__).parent), os.environ.get("PYTHONPATH", "")]),
           "PYTHONFAULTHANDLER": "1"}
    return subprocess.run([sys.executable, "-c", _SEGFAULT, mode], capture_output=True, text=True, env=env,
                          timeout=120)


def test_faulthandler_reports_a_segfault_after_pycolmap_is_imported():
    pytest.importorskip("pycolmap")
    restored = _crash("restored")
    assert restored.returncode != 0
    assert "Fatal Python error: Segmentation fault" in restored.stderr, restored.stderr[-2000:]
    assert 'File "<string>", line 7' in restored.stderr  # the Python line that crashed
    # the reason for the module: with only PYTHONFAULTHANDLER (enabled before the import), glog's report alone
    plain = _crash("plain")
    assert plain.returncode != 0
    assert "Fatal Python error" not in plain.stderr, (
        "pycolmap no longer replaces faulthandler's handler: tests/crash_reports.py may go")
