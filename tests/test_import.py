"""``import camgeo`` needs NumPy only.

Each check runs in a fresh interpreter (``sys.modules`` of the test process already
holds torch/cv2), with a meta-path finder that makes ``torch``, ``cv2`` and ``scipy``
unimportable.  Every registered camera model must then still project and unproject.
"""

from __future__ import annotations

import importlib
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

BLOCKER = textwrap.dedent(
    """
    import sys

    BLOCKED = ("torch", "cv2", "scipy")

    class _Blocker:
        def find_spec(self, name, path=None, target=None):
            if name.split(".")[0] in BLOCKED:
                raise ImportError(f"{name} is blocked in this test")
            return None

    sys.meta_path.insert(0, _Blocker())
    """
)


def _run(body: str) -> dict:
    code = BLOCKER + f"TESTS_DIR = {str(Path(__file__).parent)!r}\n" + textwrap.dedent(body)
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert proc.returncode == 0, f"subprocess failed:\nSTDOUT:\n{proc.stdout}\nSTDERR:\n{proc.stderr}"
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_blocker_really_blocks() -> None:
    out = _run(
        """
        import json
        res = {}
        for name in BLOCKED:
            try:
                __import__(name)
                res[name] = "imported"
            except ImportError:
                res[name] = "blocked"
        print(json.dumps(res))
        """
    )
    assert out == {"torch": "blocked", "cv2": "blocked", "scipy": "blocked"}


def test_import_without_torch_cv2_scipy_every_model_works() -> None:
    out = _run(
        """
        import json, math
        import numpy as np
        import camgeo

        sys.path.insert(0, TESTS_DIR)
        from test_camera_battery import CASES  # representative camera of every model

        res = {}
        for name in camgeo.list_camera_models():
            if name not in CASES:  # reported by test_camera_battery
                continue
            cam = CASES[name].make()
            pts = np.array([[0.1, -0.2, 1.0], [0.0, 0.0, 1.0], [-0.3, 0.1, 2.0]])
            uv, ok = cam.project(pts)
            rays, rok = cam.unproject(uv)
            err = float(np.abs(rays - pts / np.linalg.norm(pts, axis=-1, keepdims=True)).max())
            res[name] = [bool(ok.all()), bool(rok.all()), err]
        res["_loaded"] = sorted(m for m in ("torch", "cv2", "scipy") if m in __import__("sys").modules)
        print(json.dumps(res))
        """
    )
    loaded = out.pop("_loaded")
    assert loaded == []
    assert "pinhole" in out and "kannala_brandt" in out and "equirectangular" in out
    for name, (ok, rok, err) in out.items():
        assert ok and rok, f"{name}: project/unproject invalid without torch/cv2/scipy"
        assert err < 1e-9, f"{name}: round trip error {err}"


def test_import_does_not_load_heavy_modules() -> None:
    """Even when torch/cv2 are installed, ``import camgeo`` does not import them."""
    code = textwrap.dedent(
        """
        import json, sys
        import camgeo
        camgeo.list_camera_models()
        print(json.dumps(sorted(m for m in ("torch", "cv2", "scipy", "matplotlib") if m in sys.modules)))
        """
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout.strip().splitlines()[-1]) == []


@pytest.mark.parametrize("package", ["camgeo", "camgeo.warping", "camgeo.io", "camgeo.cli", "dac_models", "dac_models.cli",
                                     "dac_models.infer", "dac_models.data", "dac_models.train", "dac_models.heads",
                                     "dac_models.evaluate", "camgeo.calib"])
def test_every_name_a_facade_lists_resolves(package: str) -> None:
    """Each public name of a lazy facade imports (a table entry pointing at a moved module fails here)."""
    if package.startswith("dac_models"):
        pytest.importorskip("torch")
    mod = importlib.import_module(package)
    missing = []
    for name in mod.__all__:
        try:
            getattr(mod, name)
        except (AttributeError, ImportError) as exc:
            missing.append(f"{name}: {exc}")
    assert missing == []
    assert set(mod.__all__) <= set(dir(mod))


def test_camgeo_facade_lists_the_camera_api_and_every_builtin_camera_class() -> None:
    """camgeo's table of lazily served names holds camgeo.cameras' API and every registered built-in
    camera class under its class name, pointing at the module that defines it (a model added to the
    registry but not to the table, or a class moved to another module, fails here)."""
    import camgeo
    import camgeo.cameras as cameras

    table = camgeo._LAZY
    for name in cameras.__all__:
        assert name in table, name
        assert getattr(camgeo, name) is getattr(cameras, name)
    builtin = [cls for cls in map(cameras.model_class, cameras.list_camera_models())
               if cls.__module__.startswith("camgeo.")]  # not a plugin's model (served by its own package)
    assert len(builtin) >= 12
    for cls in builtin:
        assert table.get(cls.__name__) == cls.__module__.removeprefix("camgeo."), cls.__name__
        assert getattr(camgeo, cls.__name__) is cls
