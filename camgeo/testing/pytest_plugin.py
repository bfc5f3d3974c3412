"""A pytest plugin for suites that test camera models: fixtures and a hypothesis profile.

Enable it with ``-p camgeo.testing.pytest_plugin`` (or through the ``pytest11`` entry point of the
installed package, when it declares one).  It provides

* ``camgeo_model`` -- parametrised over every registered model name (plugins included), so that
  ``def test_contract(camgeo_model): check_camera_model(camgeo_model)`` is the whole battery;
* ``camgeo_camera`` -- the representative camera of ``camgeo_model`` (its ``ModelSpec.example``);
* ``camgeo_max_examples`` -- the ``--camgeo-max-examples`` option (default 10);
* the hypothesis profiles ``camgeo-ci`` (no deadline, derandomized, too-slow health check off) and
  ``camgeo-dev``: with ``CI=true`` and no profile chosen otherwise (``HYPOTHESIS_PROFILE``,
  ``--hypothesis-profile`` or a ``conftest.py`` that loads its own), ``camgeo-ci`` is loaded.
"""

from __future__ import annotations

import os
from typing import Any

import pytest
from hypothesis import HealthCheck, settings

settings.register_profile("camgeo-ci", deadline=None, derandomize=True, max_examples=60, print_blob=True,
                          suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("camgeo-dev", deadline=2000, max_examples=30, suppress_health_check=[HealthCheck.too_slow])


def pytest_addoption(parser: Any) -> None:
    group = parser.getgroup("camgeo")
    group.addoption("--camgeo-max-examples", type=int, default=10,
                    help="hypothesis examples per camera property (the camgeo_max_examples fixture)")


def _on_ci() -> bool:
    return os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")


def pytest_configure(config: Any) -> None:
    chosen = os.environ.get("HYPOTHESIS_PROFILE") or config.getoption("hypothesis_profile", None)
    if not chosen and _on_ci() and getattr(settings, "_current_profile", "default") == "default":
        settings.load_profile("camgeo-ci")


def pytest_generate_tests(metafunc: Any) -> None:
    if "camgeo_model" in metafunc.fixturenames:
        from camgeo import list_camera_models

        names = list_camera_models()
        metafunc.parametrize("camgeo_model", names, ids=names)


@pytest.fixture
def camgeo_camera(camgeo_model: str) -> Any:
    """The representative camera of ``camgeo_model`` (its ``ModelSpec.example``)."""
    from camgeo import model_class

    from ._spec import model_spec

    return model_spec(camgeo_model).make_example(model_class(camgeo_model))


@pytest.fixture
def camgeo_max_examples(request: Any) -> int:
    """Examples per property, from ``--camgeo-max-examples``."""
    return int(request.config.getoption("camgeo_max_examples"))
