"""The example plugins' own test suites (``plugins/*/tests``) pass: CI runs ``pytest tests camgeo
dac_models``, so this runs them in a subprocess pytest (with camgeo's pytest plugin, for its
fixtures and hypothesis profile) and checks that they passed and that tests ran."""

from __future__ import annotations

import importlib.metadata
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SUITES = sorted(str(p.relative_to(ROOT)) for p in ROOT.glob("plugins/*/tests") if p.is_dir())


def _plugin_args() -> list[str]:
    """``-p camgeo.testing.pytest_plugin`` unless an installed ``pytest11`` entry point loads it already."""
    loaded = any(ep.value.split(":")[0] == "camgeo.testing.pytest_plugin"
                 for ep in importlib.metadata.entry_points(group="pytest11"))
    return [] if loaded else ["-p", "camgeo.testing.pytest_plugin"]


def test_plugin_suites_pass() -> None:
    pytest.importorskip("dac_plugin_example")
    assert SUITES, "no plugins/*/tests directory"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *_plugin_args(), *SUITES],
                         cwd=ROOT, capture_output=True, text=True, env=env, timeout=600)
    tail = out.stdout[-4000:] + out.stderr[-2000:]
    assert out.returncode == 0, tail
    passed = re.search(r"(\d+) passed", out.stdout)
    assert passed and int(passed.group(1)) > 0, tail
    assert not re.search(r"\d+ (failed|error)", out.stdout), tail
