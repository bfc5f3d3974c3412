"""camgeo.testing: the public camera contract, its strategies, camera models from plugins and the
pytest plugin (issue 32).

Models broken on purpose (an inverse slightly wrong beyond 60 degrees, a pinhole that mirrors points
behind it into the image, a ``to_dict`` that drops a distortion term) are each caught with a message
naming the model and the property; every built-in passes; the strategies draw every registered model;
the example plugin's entry-point model is listed, goes through a camera file, and a name clash is an
error naming both sources.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import textwrap
from pathlib import Path
from typing import Any, Iterator, List, Type

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

import camgeo
from camgeo import CameraModel, KannalaBrandt, Pinhole
from camgeo.cameras import _registry
from camgeo.testing import (
    BUILTIN_SPECS,
    PROPERTIES,
    cameras,
    check_camera_model,
    check_dict_round_trip,
    check_domain,
    check_property,
    check_round_trip_pixels,
    check_round_trip_rays,
    erp_views,
    model_spec,
    pixels,
    points,
    rays,
    rotations,
)

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------- models broken on purpose
class WrongBeyond60(KannalaBrandt):
    """Kannala-Brandt whose inverse tilts rays by 1e-7 rad, only beyond 60 degrees from +z."""

    model = "kb_wrong_beyond_60"

    def _unproject_normalized(self, xp: Any, mx: Any, my: Any) -> Any:
        rays, valid = super()._unproject_normalized(xp, mx, my)
        x, y, z = rays[..., 0], rays[..., 1], rays[..., 2]
        tz = z + 1e-7
        n = xp.sqrt(x * x + y * y + tz * tz)
        tilted = xp.stack([x / n, y / n, tz / n], axis=-1)
        return xp.where((z < math.cos(math.radians(60.0)))[..., None], tilted, rays), valid


class MirrorPinhole(Pinhole):
    """A pinhole that marks points behind it valid (their mirror images land in the picture)."""

    model = "mirror_pinhole"

    def _project_normalized(self, xp: Any, points: Any) -> Any:
        z = points[..., 2]
        safe = xp.where(z != 0, z, xp.ones_like(z))
        return points[..., 0] / safe, points[..., 1] / safe, z != 0


class DropsK4(KannalaBrandt):
    """Kannala-Brandt whose to_dict forgets k4."""

    model = "kb_drops_k4"

    def to_dict(self) -> dict:
        d = super().to_dict()
        d["params"].pop("k4")
        return d


@pytest.fixture
def registered() -> Iterator[Any]:
    """Register broken models like a plugin would (so that pickling and camera_from_dict find them)."""
    added: List[str] = []

    def add(cls: Type[CameraModel]) -> Type[CameraModel]:
        _registry._MODELS.add(cls.model, cls, source=f"{__name__}.{cls.__name__}")
        added.append(cls.model)
        return cls

    yield add
    for name in added:
        _registry._MODELS.remove(name)


def _failure(fn: Any, *args: Any, **kw: Any) -> str:
    with pytest.raises(AssertionError) as info:
        fn(*args, **kw)
    return str(info.value)


def test_inverse_wrong_beyond_60_degrees_is_caught(registered: Any) -> None:
    registered(WrongBeyond60)
    msg = _failure(check_round_trip_rays, WrongBeyond60, max_examples=20)
    assert "'kb_wrong_beyond_60'" in msg and "'round_trip_rays'" in msg and "minimal failing example" in msg
    assert "deg from +z" in msg  # the example names the angle, beyond 60
    angle = float(msg.split(" deg from +z")[0].rsplit("(", 1)[1])
    assert angle > 60.0
    msg = _failure(check_round_trip_pixels, WrongBeyond60, max_examples=20)
    assert "'kb_wrong_beyond_60'" in msg and "'round_trip_pixels'" in msg
    # the same camera's points below 60 degrees round-trip: the defect is where it was put
    cam = WrongBeyond60(**BUILTIN_SPECS["kannala_brandt"].example)
    check_property(cam, "batch_shapes", max_examples=5)


def test_pinhole_marking_points_behind_valid_is_caught(registered: Any) -> None:
    registered(MirrorPinhole)
    msg = _failure(check_domain, MirrorPinhole, max_examples=10)
    assert "'mirror_pinhole'" in msg and "'domain'" in msg and "beyond the domain's 90.0 deg" in msg
    msg = _failure(check_camera_model, MirrorPinhole, max_examples=10)
    assert "'mirror_pinhole'" in msg and ("'round_trip_rays'" in msg or "'domain'" in msg)


def test_to_dict_dropping_a_term_is_caught(registered: Any) -> None:
    registered(DropsK4)
    msg = _failure(check_dict_round_trip, DropsK4, max_examples=5)
    assert "'kb_drops_k4'" in msg and "'dict_round_trip'" in msg and "['k4']" in msg


def test_a_lone_camera_is_checked_too() -> None:
    msg = _failure(check_domain, MirrorPinhole(width=640, height=480, fx=500, fy=500, cx=319.5, cy=239.5),
                   max_examples=10)
    assert "'mirror_pinhole'" in msg and "camera = MirrorPinhole(" in msg


def test_skip_needs_a_known_property_and_a_reason(registered: Any) -> None:
    registered(MirrorPinhole)
    reasons = {"domain": "mirrors on purpose", "round_trip_rays": "mirrored points come back in front"}
    done = check_camera_model(MirrorPinhole, max_examples=2, skip=reasons)
    assert set(done) == set(PROPERTIES) - set(reasons)
    with pytest.raises(ValueError, match="reason"):
        check_camera_model(MirrorPinhole, skip={"domain": ""})
    with pytest.raises(ValueError, match="no_such_property"):
        check_camera_model(MirrorPinhole, skip={"no_such_property": "x"})
    with pytest.raises(ValueError, match="no_such_property"):
        check_property(MirrorPinhole, "no_such_property")


def test_model_without_a_spec_is_named() -> None:
    class Bare(CameraModel):
        model = "bare_model"
        param_names = ("fx", "fy", "cx", "cy", "q")

    with pytest.raises(LookupError, match="'bare_model'.*testing_spec"):
        model_spec(Bare)
    with pytest.raises(LookupError, match="bare_model"):
        cameras(models=[Bare])


# ------------------------------------------------------------------ every built-in
@pytest.mark.parametrize("name", sorted(BUILTIN_SPECS))
def test_every_builtin_meets_the_contract(name: str) -> None:
    assert check_camera_model(name, max_examples=3) == list(PROPERTIES)


# ------------------------------------------------------------------------ strategies
def test_cameras_draw_every_registered_model() -> None:
    seen: set = set()

    @settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
    @given(cameras())
    def draw(cam: CameraModel) -> None:
        assert isinstance(cam, CameraModel) and cam.model in camgeo.list_camera_models()
        seen.add(cam.model)

    draw()
    assert seen == set(camgeo.list_camera_models())


@settings(max_examples=20, deadline=None)
@given(data=__import__("hypothesis").strategies.data())
def test_inputs_lie_where_they_say(data: Any) -> None:
    cam = data.draw(cameras(models=["kannala_brandt", "pinhole", "equirectangular"]))
    uv = data.draw(pixels(cam, n=5))
    assert uv.shape == (5, 2) and cam.contains(uv).all()
    far = data.draw(pixels(cam, inside_image=False))
    assert far.shape == (2,)
    r = data.draw(rays(cam, n=3))
    assert cam.project(r)[1].all() and np.allclose(np.linalg.norm(r, axis=-1), 1.0)
    p = data.draw(points(cam, depth=(0.5, 2.0)))
    assert bool(cam.project(p)[1]) and 0.5 - 1e-12 <= np.linalg.norm(p) <= 2.0 + 1e-12
    R = data.draw(rotations())
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(R) - 1.0) < 1e-12
    view = data.draw(erp_views())
    assert isinstance(view, camgeo.ErpView) and abs(view.pitch) <= math.radians(60) + 1e-9


@settings(max_examples=15, deadline=None)
@given(cam=cameras(max_fov=math.radians(120)))
def test_max_fov_is_respected(cam: CameraModel) -> None:
    assert 2 * cam.fov(samples=201).max_angle <= math.radians(120)


def test_torch_cameras_and_bad_arguments() -> None:
    torch = pytest.importorskip("torch")

    @settings(max_examples=3, deadline=None)
    @given(cameras(models=["double_sphere"], backend="torch", dtype=torch.float32))
    def draw(cam: CameraModel) -> None:
        assert cam.fx.dtype == torch.float32

    draw()
    with pytest.raises(ValueError, match="backend"):
        cameras(backend="jax")
    with pytest.raises(ValueError, match="dtype"):
        cameras(dtype=np.float32)
    with pytest.raises(ValueError, match="max_fov"):
        cameras(max_fov=-1.0)
    with pytest.raises(ValueError, match="depth"):
        points(Pinhole(width=4, height=4, fx=1, fy=1, cx=1, cy=1), depth=(2.0, 1.0))


# --------------------------------------------------------------- plugin camera models
def test_entry_point_model_is_listed_and_goes_through_a_camera_file(tmp_path: Path) -> None:
    pytest.importorskip("dac_plugin_example")
    assert "equisolid" in camgeo.list_camera_models()
    cls = camgeo.model_class("equisolid")
    assert cls.__module__ == "dac_plugin_example.camera"
    assert "dac-plugin-example" in _registry._MODELS.source("equisolid")
    cam = model_spec(cls).make_example(cls)
    for ext in ("json", "yaml"):
        path = tmp_path / f"cam.{ext}"
        camgeo.io.save_camera(cam, path)
        assert camgeo.io.load_camera(path) == cam
    assert camgeo.camera_from_dict(json.loads(json.dumps(cam.to_dict()))) == cam


class _Dist:
    name = "clashing-dist"


class _EntryPoint:
    def __init__(self, name: str, value: str, obj: Any) -> None:
        self.name, self.value, self.dist, self._obj = name, value, _Dist(), obj

    def load(self) -> Any:
        if isinstance(self._obj, Exception):
            raise self._obj
        return self._obj


def test_clash_with_a_builtin_names_both_sources() -> None:
    class Clash(Pinhole):
        model = "pinhole"

    table = _registry.Lookup("camera model")
    table.add("pinhole", Pinhole, source="camgeo.cameras.pinhole.Pinhole")
    with pytest.raises(ValueError, match=r"'pinhole' is registered twice: by camgeo\.cameras\.pinhole\.Pinhole "
                                         r"and by plugin 'clashing-dist'"):
        _registry.load_plugins(table, [_EntryPoint("pinhole", "pkg:Clash", Clash)])


def test_broken_entry_points_warn_naming_the_distribution() -> None:
    table = _registry.Lookup("camera model")
    eps = [_EntryPoint("gone", "no_such_module:X", ModuleNotFoundError("No module named 'no_such_module'")),
           _EntryPoint("notacamera", "pkg:thing", object())]
    with pytest.warns(_registry.CameraPluginWarning, match="clashing-dist") as rec:
        _registry.load_plugins(table, eps)
    assert len(rec) == 2 and "no_such_module" in str(rec[0].message) and "CameraModel" in str(rec[1].message)
    assert table.names() == []


def _fake_dist(root: Path, entry_points: str, module: str = "") -> None:
    info = root / "fakecam-0.1.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fakecam\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[camgeo.camera_models]\n" + entry_points)
    if module:
        (root / "fakecam_mod.py").write_text(module)


def _python(code: str, path: Path, **env: str) -> subprocess.CompletedProcess:
    full = {**os.environ, "PYTHONPATH": f"{path}{os.pathsep}{ROOT}", **env}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          env=full, timeout=120)


def test_installed_broken_and_clashing_plugins(tmp_path: Path) -> None:
    """Real entry points of an installed distribution (a dist-info on sys.path): a broken one warns and
    camgeo keeps working; a clashing one is an error naming both; the switch turns plugins off."""
    _fake_dist(tmp_path / "broken", "gone = no_such_module:Camera\n")
    out = _python("""
        import warnings, sys
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            import camgeo
            assert "hypothesis" not in sys.modules
            print(len(camgeo.list_camera_models()), [str(x.message) for x in w])
        """, tmp_path / "broken")
    assert out.returncode == 0, out.stderr
    assert "could not load the camera-model plugin gone = no_such_module:Camera (distribution 'fakecam'" in out.stdout
    _fake_dist(tmp_path / "clash", "pinhole = fakecam_mod:Clash\n",
               "import camgeo\nclass Clash(camgeo.Pinhole):\n    model = 'pinhole'\n")
    code = "import camgeo\ntry:\n    camgeo.list_camera_models()\nexcept ValueError as e:\n    print('ERR', e)\n"
    out = _python(code, tmp_path / "clash")
    assert out.returncode == 0, out.stderr
    assert "ERR camera model 'pinhole' is registered twice: by camgeo.cameras.pinhole.Pinhole and by plugin " \
           "'fakecam' (fakecam_mod.Clash" in out.stdout
    out = _python(code + "print(len(camgeo.list_camera_models()))", tmp_path / "clash", CAMGEO_DISABLE_PLUGINS="1")
    assert out.returncode == 0 and "ERR" not in out.stdout, out.stdout + out.stderr


def test_testing_without_hypothesis_names_the_extra(tmp_path: Path) -> None:
    out = _python("""
        import sys
        class Block:
            def find_spec(self, name, path=None, target=None):
                if name.split(".")[0] == "hypothesis":
                    raise ModuleNotFoundError("No module named 'hypothesis'", name="hypothesis")
        sys.meta_path.insert(0, Block())
        import camgeo
        camgeo.list_camera_models()
        try:
            import camgeo.testing
        except ImportError as e:
            print("ImportError:", e)
        """, tmp_path, CAMGEO_DISABLE_PLUGINS="1")
    assert out.returncode == 0, out.stderr
    assert "ImportError: camgeo.testing needs hypothesis: pip install 'camgeo-dac[testing]'" in out.stdout


# ------------------------------------------------------------------- the pytest plugin
def test_pytest_plugin_gives_the_battery_in_one_line(tmp_path: Path) -> None:
    (tmp_path / "test_downstream.py").write_text(textwrap.dedent("""
        from hypothesis import settings
        from camgeo.testing import check_property


        def test_contract(camgeo_model, camgeo_max_examples):
            check_property(camgeo_model, "contains", max_examples=camgeo_max_examples)


        def test_camera(camgeo_camera, camgeo_model):
            assert camgeo_camera.model == camgeo_model


        def test_profile():  # camgeo-ci, or hypothesis' own CI profile where it chose that first
            assert "camgeo-ci" in settings._profiles
            assert settings._current_profile in ("camgeo-ci", "ci")
            assert settings.default.deadline is None and settings.default.derandomize
        """))
    (tmp_path / "pytest.ini").write_text("[pytest]\n")
    env = {**os.environ, "CI": "true", "PYTHONPATH": str(ROOT)}
    env.pop("HYPOTHESIS_PROFILE", None)
    from test_plugin_suite import _plugin_args  # -p ..., unless a pytest11 entry point loads it already

    out = subprocess.run([sys.executable, "-m", "pytest", "-q", *_plugin_args(), "-p",
                          "no:cacheprovider", "--camgeo-max-examples", "1", "test_downstream.py"],
                         cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
    n = len(camgeo.list_camera_models())
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert f"{2 * n + 1} passed" in out.stdout, out.stdout[-2000:]
