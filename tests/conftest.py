"""Shared pytest configuration: hypothesis profiles, optional-dependency skips, fixtures.

Hypothesis profiles
    ``ci``  -- no deadline (shared CI machines are slow and noisy), derandomized
               (the same examples on every run), a moderate number of examples.
    ``dev`` -- the default locally: random examples, fewer of them, a generous deadline.
The profile comes from ``HYPOTHESIS_PROFILE`` if set, else ``ci`` when ``CI=true``
(as on GitHub Actions and in ``.ci/run``), else ``dev``.

Helpers importable from tests as ``from conftest import ...`` (``tests/`` has no
``__init__.py``, so pytest's default import mode puts it on ``sys.path``):

* ``requires_torch`` / ``requires_cv2`` / ``requires_pycolmap`` / ``requires_cuda`` --
  ``pytest.mark.skipif`` markers.
* ``torch_or_skip()`` -- ``import torch`` or skip the calling test.
* ``assert_pixel_round_trip(cam, uv)`` -- ``uv`` unprojects to a valid unit ray that
  projects back onto ``uv``; ``assert_matches_pycolmap(cam, pc, pts)`` -- projection and
  unit rays equal pycolmap's (shifted by its half pixel) at ``pts``;
  ``assert_file_error(load, path, text, match, **load_kw)`` -- a file holding ``text`` is
  refused by ``load`` with a ``CameraFileError`` matching ``match``.
* fixtures ``rng`` (seeded ``numpy.random.Generator``), ``torch_mod`` (the torch
  module, skipping without it), ``device`` (parametrised over ``cpu`` and, when
  present, ``cuda``), ``tmp_cwd`` (run inside a temporary directory).
"""

from __future__ import annotations

import importlib.util
import os
from typing import Any, Iterator, Optional

# No test may reach a real host: the Hugging Face client starts offline (read at its import, and by
# dac_models.weights.hub on every call) and without telemetry; tests/test_hub.py serves a loopback hub instead.
os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("HF_HUB_DISABLE_TELEMETRY", "1")
# importing openvino sends a usage event to Intel unless opted out (its ovc package), in every test process
os.environ.setdefault("OPENVINO_TELEMETRY_OPTOUT", "1")

import crash_reports  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, settings  # noqa: E402

# ------------------------------------------------------------- crash reports
_CRASH_STREAM: Optional[Any] = None


def pytest_configure(config: pytest.Config) -> None:
    global _CRASH_STREAM
    _CRASH_STREAM = crash_reports.stderr_copy()


def pytest_collection_finish(session: pytest.Session) -> None:
    """faulthandler back over what the test modules' imports installed (see tests/crash_reports.py)."""
    if _CRASH_STREAM is not None:
        crash_reports.enable(_CRASH_STREAM)


# ---------------------------------------------------------------- hypothesis
settings.register_profile(
    "ci",
    deadline=None,
    derandomize=True,
    max_examples=60,
    print_blob=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "dev",
    deadline=2000,
    max_examples=30,
    suppress_health_check=[HealthCheck.too_slow],
)


def _profile_name() -> str:
    explicit = os.environ.get("HYPOTHESIS_PROFILE")
    if explicit:
        return explicit
    return "ci" if os.environ.get("CI", "").lower() in ("1", "true", "yes") else "dev"


settings.load_profile(_profile_name())


# ------------------------------------------------------- optional dependencies
def _has(module: str) -> bool:
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


HAS_TORCH = _has("torch")
HAS_CV2 = _has("cv2")
HAS_PYCOLMAP = _has("pycolmap")


def _has_cuda() -> bool:
    if not HAS_TORCH:
        return False
    import torch

    return bool(torch.cuda.is_available())


requires_torch = pytest.mark.skipif(not HAS_TORCH, reason="torch is not installed")
requires_cv2 = pytest.mark.skipif(not HAS_CV2, reason="OpenCV (cv2) is not installed")
requires_pycolmap = pytest.mark.skipif(not HAS_PYCOLMAP, reason="pycolmap is not installed")
requires_cuda = pytest.mark.skipif(not _has_cuda(), reason="needs a CUDA device")


def torch_or_skip() -> Any:
    """Return the ``torch`` module, or skip the calling test when it is missing."""
    return pytest.importorskip("torch")


# ------------------------------------------------------------------ fixtures
@pytest.fixture
def rng() -> np.random.Generator:
    """A seeded NumPy generator (fresh per test, so tests are independent)."""
    return np.random.default_rng(20250611)


@pytest.fixture
def torch_mod() -> Any:
    """The torch module; skips the test when torch is not installed."""
    return torch_or_skip()


def _devices() -> list[Any]:
    devs: list[Any] = ["cpu"]
    devs.append(pytest.param("cuda", marks=[requires_cuda, pytest.mark.cuda]))
    return devs


@pytest.fixture(params=_devices())
def device(request: pytest.FixtureRequest) -> str:
    """Torch device name: ``"cpu"`` always, ``"cuda"`` when a GPU is present."""
    torch_or_skip()
    return str(request.param)


@pytest.fixture
def tmp_cwd(tmp_path: Any, monkeypatch: pytest.MonkeyPatch) -> Iterator[Any]:
    """Run the test with a fresh temporary directory as the working directory."""
    monkeypatch.chdir(tmp_path)
    yield tmp_path


@pytest.fixture(scope="module")
def one_torch_thread() -> Iterator[None]:
    """Torch on one intra-op thread for the module (the suite shares two cores); restored after."""
    torch = torch_or_skip()
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


# ---------------------------------------------------------------- shared checks
def assert_pixel_round_trip(cam: Any, uv: np.ndarray, tol: float = 1e-6) -> None:
    """``uv`` unprojects to a valid unit ray that projects back onto ``uv`` (within ``tol`` px)."""
    rays, ok = cam.unproject(uv)
    assert ok
    assert abs(np.linalg.norm(rays) - 1) < 1e-12
    uv2, ok2 = cam.project(rays)
    assert ok2
    assert np.abs(uv2 - uv).max() < tol


def assert_matches_pycolmap(cam: Any, pc: Any, pts: np.ndarray, tol: float = 1e-9,
                            ray_tol: Optional[float] = None) -> None:
    """Projection of ``pts`` (pixels, within ``tol``) and unit rays of the pixels (within ``ray_tol``,
    default ``tol``) agree with the pycolmap camera ``pc`` (COLMAP's pixel centres are at +0.5)."""
    uv, ok = cam.project(pts)
    assert ok.all()
    assert np.abs(uv - (pc.img_from_cam(pts) - 0.5)).max() < tol
    rays, ok = cam.unproject(uv)
    assert ok.all()
    assert np.abs(rays - pc.cam_ray_from_img(uv + 0.5)).max() < (tol if ray_tol is None else ray_tol)


def assert_gradcheck(cam: Any, X: np.ndarray) -> Any:
    """torch.autograd.gradcheck of ``project`` at the points ``X`` and of ``unproject`` at their
    pixels (float64, every point must be valid); returns the pixel tensor (``requires_grad``)."""
    import torch
    from torch.autograd import gradcheck

    Xt = torch.tensor(X, dtype=torch.float64, requires_grad=True)
    uv, ok = cam.project(X)
    assert ok.all()
    assert gradcheck(lambda p: cam.project(p)[0], (Xt,), eps=1e-7, atol=1e-6)
    uvt = torch.tensor(uv, dtype=torch.float64, requires_grad=True)
    assert gradcheck(lambda q: cam.unproject(q)[0], (uvt,), eps=1e-6, atol=1e-6)
    return uvt


def assert_file_error(load: Any, path: Any, text: str, match: str, **load_kw: Any) -> None:
    """``load(path, **load_kw)`` of a file holding ``text`` raises a ``CameraFileError`` matching ``match``."""
    from camgeo.io import CameraFileError

    path.write_text(text)
    with pytest.raises(CameraFileError, match=match):
        load(path, **load_kw)
