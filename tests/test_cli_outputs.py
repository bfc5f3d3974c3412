"""What a new user meets first: missing extras named, quiet broken pipes, --version, the files written.

Missing modules are simulated (``sys.modules[name] = None`` in-process or in a child
interpreter), never uninstalled.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import types
from pathlib import Path

import numpy as np
import pytest

import camgeo
from camgeo import _extras
from camgeo.cli import _util as _cliutil

ROOT = Path(__file__).resolve().parents[1]


def _child(code: str, *, block: str = "", stdout=subprocess.PIPE) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter, with the module ``block`` made unimportable first."""
    pre = f"import sys; sys.modules[{block!r}] = None\n" if block else ""
    return subprocess.run([sys.executable, "-c", pre + code], stdout=stdout, stderr=subprocess.PIPE, text=True,
                          cwd=ROOT, timeout=300)


# -- the extras table ----------------------------------------------------------------------------------------
def test_the_extras_table_matches_pyproject():
    tomllib = pytest.importorskip("tomllib")
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["optional-dependencies"]

    def names(extra):  # distribution names of an extra, its own extras ("camgeo-dac[cv,torch]") expanded
        out = set()
        for req in extras[extra]:
            base = req.split(";")[0].split(">")[0].split("=")[0].split("<")[0].strip()
            if base.startswith(_extras.DISTRIBUTION + "["):
                for sub in base[len(_extras.DISTRIBUTION) + 1:-1].split(","):
                    out |= names(sub)
            else:
                out.add(base.lower())
        return out

    for module, (dist, extra) in _extras.OPTIONAL_MODULES.items():
        assert dist.lower() in names(extra), (module, dist, extra)
        # the smallest extra: no other extra that "models" includes holds it
        smaller = [e for e in ("cv", "torch") if e != extra and dist.lower() in names(e)]
        assert not smaller, (module, smaller)
    listed = {d.lower() for d, _ in _extras.OPTIONAL_MODULES.values()}
    own = ("deploy", "openvino", "robotics", "rerun", "web", "testing", "heif")
    assert names("models").union(*(names(e) for e in own)) == listed  # every runtime dependency has an entry
    for extra in own:  # a one-feature extra is named as itself even by the dac command
        dist = next(iter(names(extra) - names("models")))
        module = next(m for m, (d, _) in _extras.OPTIONAL_MODULES.items() if d.lower() == dist)
        assert _extras.extra_for(module, "dac predict") == extra, (module, extra)


def test_missing_module_names_the_extra(capsys):
    def needs(name):
        def run(_):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return run

    assert _cliutil.run_command("dac models", needs("pluggy"), None) == 1
    err = capsys.readouterr().err
    assert err == ("dac models: error: this needs the Python package 'pluggy', which is not installed; install it "
                   "with: pip install 'camgeo-dac[models]'\n")
    assert _cliutil.run_command("camgeo", needs("scipy.optimize"), None) == 1  # a submodule: its top level
    err = capsys.readouterr().err
    assert "'scipy'" in err and "pip install 'camgeo-dac[cv]'" in err and "internal error" not in err
    assert _cliutil.run_command("camgeo", needs("yaml"), None) == 1
    assert "'pyyaml' (import yaml)" in capsys.readouterr().err

    def wrapped(_):  # a library's own ImportError, raised from the ModuleNotFoundError
        try:
            raise ModuleNotFoundError("No module named 'plyfile'", name="plyfile")
        except ImportError as exc:
            raise ImportError("save_ply needs plyfile") from exc

    assert _cliutil.run_command("dac predict", wrapped, None) == 1
    assert "'plyfile'" in capsys.readouterr().err
    # a module outside the table, and an installed module that fails to import, stay what they are
    assert _cliutil.run_command("dac", needs("some_plugin_dep"), None) == 1
    err = capsys.readouterr().err
    assert "some_plugin_dep" in err and "pip install" not in err and "\n" not in err.strip()

    def broken(_):
        raise ImportError("cannot import name 'x' from 'torch'", name="torch")

    assert _cliutil.run_command("dac", broken, None) == 1
    assert "internal error" in capsys.readouterr().err


@pytest.mark.parametrize("block, argv", [
    ("pluggy", ["models"]),
    ("huggingface_hub", ["models", "--pretrained"]),
])
def test_dac_without_an_extra_says_which(block, argv):
    r = _child(f"from dac_models.cli import main; sys.exit(main({argv!r}))", block=block)
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"'{block}'" in lines[0] and "pip install 'camgeo-dac[models]'" in lines[0]
    assert "internal error" not in lines[0] and "Traceback" not in r.stderr


def test_camgeo_without_scipy_says_which(tmp_path):
    r = _child("from camgeo.cli import main; sys.exit(main(['convert', '--example', 'kb_fisheye_200', '--to', "
               f"'double_sphere', '-o', {str(tmp_path / 'ds.json')!r}]))", block="scipy")
    assert r.returncode == 1
    assert r.stderr.strip() == ("camgeo: error: this needs the Python package 'scipy', which is not installed; "
                                "install it with: pip install 'camgeo-dac[cv]' (or this package alone: pip install "
                                "scipy)")


def test_yaml_camera_file_without_pyyaml(tmp_path, monkeypatch):
    pytest.importorskip("yaml")
    from camgeo.examples import load_example
    from camgeo.io import CameraFileError

    cam = load_example("kb_fisheye_200")
    camgeo.save_camera(cam, tmp_path / "camchain.yaml", format="kalibr")
    (tmp_path / "notes.txt").write_text("hello\nworld\n")
    monkeypatch.setitem(sys.modules, "yaml", None)
    with pytest.raises(CameraFileError) as ei:
        camgeo.load_camera(tmp_path / "camchain.yaml")
    msg = str(ei.value)
    assert "camchain.yaml" in msg and "YAML needs PyYAML" in msg and "pip install 'camgeo-dac[cv]'" in msg
    assert "plain text" not in msg
    with pytest.raises(CameraFileError, match=r"needs PyYAML.*camgeo-dac\[cv\]"):
        camgeo.load_camera(tmp_path / "camchain.yaml", format="kalibr")
    with pytest.raises(CameraFileError, match="looks like plain text"):  # not YAML: the message is unchanged
        camgeo.load_camera(tmp_path / "notes.txt")
    monkeypatch.delitem(sys.modules, "yaml")
    assert camgeo.load_camera(tmp_path / "camchain.yaml").model == cam.model


# -- broken pipe, --version ------------------------------------------------------------------------------
@pytest.mark.parametrize("code", [
    "from camgeo.cli import main; sys.exit(main(['examples']))",
    "from dac_models.cli import main; sys.exit(main(['models']))",
])
def test_a_closed_pipe_ends_the_command_quietly(code):
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the command writes (``cmd | head -0``)
    try:
        r = _child("import sys\n" + code, stdout=write)
    finally:
        os.close(write)
    assert r.returncode == _cliutil.BROKEN_PIPE_STATUS == 141
    assert r.stderr == ""


def test_version_flags_print_the_installed_version(capsys):
    from importlib.metadata import PackageNotFoundError, version

    try:
        want = version("camgeo-dac")
    except PackageNotFoundError:
        want = camgeo.__version__ + " (not installed"
    from camgeo.cli import main as camgeo_main
    from dac_models.cli import main as dac_main

    for main, prog in ((camgeo_main, "camgeo"), (dac_main, "dac")):
        with pytest.raises(SystemExit) as ei:
            main(["--version"])
        assert ei.value.code == 0
        assert capsys.readouterr().out.startswith(f"{prog} {want}")


# -- help ------------------------------------------------------------------------------------------------
def _subparser(name):
    from dac_models.cli import build_parser

    ap = build_parser()
    return next(a for a in ap._actions if a.dest == "command").choices[name]


@pytest.mark.parametrize("name", ["models", "download", "export", "eval"])
def test_every_option_has_help(name):
    if name == "eval":
        from dac_models.evaluate.cli import _build_parser

        parser = _build_parser()
    else:
        parser = _subparser(name)
    missing = [a.option_strings or a.dest for a in parser._actions if not (a.help or "").strip()]
    assert missing == []


def test_help_header_says_the_name_once():
    from dac_models.cli import build_parser

    text = build_parser().format_help()
    assert text.count("Depth Any Camera") == 1


# -- files written ---------------------------------------------------------------------------------------
def test_preview_colour_bar_shows_the_colours_in_metres():
    pytest.importorskip("cv2")
    pytest.importorskip("matplotlib")
    from dac_models.infer.writers import PREVIEW_MIN_HEIGHT, colorize_depth, colour_bar, preview_image

    h, w = 240, 320
    depth = np.tile(np.linspace(1.0, 9.0, w), (h, 1))
    valid = np.ones((h, w), bool)
    valid[:10] = False
    image = np.full((h, w, 3), 77, np.uint8)
    rgb, (lo, hi) = preview_image(image, depth, valid)
    assert rgb.shape[0] == h and rgb.shape[1] > 2 * w
    assert np.array_equal(rgb[:, :w], image)
    assert np.array_equal(rgb[:, w:2 * w], colorize_depth(depth, valid))  # the data panel is unchanged
    assert (lo, hi) == (pytest.approx(np.percentile(depth[valid], 2)), pytest.approx(np.percentile(depth[valid], 98)))
    bar, ticks = colour_bar(h, lo, hi)
    assert np.array_equal(rgb[:, 2 * w:], bar)
    values = [t for t, _ in ticks]
    rows = [y for _, y in ticks]
    assert len(ticks) >= 4 and values == sorted(values) and rows == sorted(rows, reverse=True)  # far is up
    assert lo <= values[0] and values[-1] <= hi
    # the strip's colour at each labelled row is that value's colour in the depth panel
    strip = bar[:, bar.shape[1] // 10 + 3]  # a column inside the strip
    for t, y in ticks:
        want = colorize_depth(np.array([[t]]), np.array([[True]]), lo, hi)[0, 0].astype(int)
        assert np.abs(strip[y].astype(int) - want).max() <= 12, (t, y)
    assert bar[:ticks[-1][1] - 4].max() > 200  # (anti-aliased) white text above the top tick: the "range [m]" title
    # a tiny image is padded below so that the labels fit; its panels keep their place
    small, _ = preview_image(image[:40, :50], depth[:40, :50], valid[:40, :50])
    assert small.shape[0] == PREVIEW_MIN_HEIGHT and np.array_equal(small[:40, :50], image[:40, :50])


def _fake_prediction(h=24, w=32):
    cam = camgeo.Pinhole(width=w, height=h, fx=30, fy=30, cx=(w - 1) / 2, cy=(h - 1) / 2)
    rays, ok = cam.rays()
    rng = np.where(ok, 2.0 + np.arange(h * w).reshape(h, w) / (h * w), np.nan).astype(np.float32)
    valid = ok.copy()
    valid[0, :5] = False
    patch = types.SimpleNamespace(to_dict=lambda: {"model": "erp-patch"}, height=10, width=20)
    return types.SimpleNamespace(range=rng, valid=valid, z=rng * rays[..., 2], z_valid=valid,
                                 points=rng[..., None] * rays, camera=cam, patch=patch, pitch=0.0, roll=0.0,
                                 scale_factor=0.357, frame=None)


def test_ply_stride_for_images_and_sequences(tmp_path):
    pytest.importorskip("plyfile")
    pytest.importorskip("cv2")
    from dac_models.infer.writers import SequenceWriter, write_prediction

    pred = _fake_prediction()
    image = np.full((24, 32, 3), 50, np.uint8)
    files = write_prediction(pred, image, tmp_path, "a", ply_stride=3, preview=False)
    pts, cols = camgeo.load_ply(files["ply"])
    sub = pred.valid[::3, ::3]
    assert pts.shape == (sub.sum(), 3) and cols is not None
    np.testing.assert_allclose(pts, pred.points[::3, ::3][sub], rtol=1e-6)
    meta = json.loads(Path(files["meta"]).read_text())
    assert meta["ply"] == {"file": "a.ply", "stride": 3} and "preview" not in meta
    full = write_prediction(pred, image, tmp_path, "b")  # default: every pixel, and the preview
    assert camgeo.load_ply(full["ply"])[0].shape == (pred.valid.sum(), 3)
    assert json.loads(Path(full["meta"]).read_text())["preview"]["layout"] == "input | range | colour bar"
    # the raw data files are what they were: range in metres, NaN where undefined
    np.testing.assert_array_equal(np.load(full["range_npy"]), np.where(pred.valid, pred.range, np.nan))
    with pytest.raises(ValueError, match="ply_stride"):
        write_prediction(pred, image, tmp_path, "c", ply_stride=0)
    # sequences: no point cloud unless asked (ply_every), then every ply_stride-th pixel
    w = SequenceWriter(tmp_path / "seq", preview=False)
    assert "ply" not in w.write_files(pred) and w.ply_every == 0
    w = SequenceWriter(tmp_path / "seq2", preview=False, ply_every=1, ply_stride=2)
    got = w.write_files(pred)
    assert camgeo.load_ply(got["ply"])[0].shape == (pred.valid[::2, ::2].sum(), 3)
    assert w.close()["ply_stride"] == 2


def test_ply_stride_flag_is_checked(capsys):
    from dac_models.cli import main

    with pytest.raises(SystemExit) as ei:
        main(["predict", "x.png", "--camera", "example:kb_fisheye_200", "-o", "out", "--ply-stride", "0"])
    assert ei.value.code == 2 and "--ply-stride" in capsys.readouterr().err


def test_demo_figure_explains_the_scale_and_names_dac_once(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from dac_models import demo

    pred = _fake_prediction()
    predictor = types.SimpleNamespace(predict=lambda *a, **k: pred, name="tiny", source="test",
                                      config=types.SimpleNamespace(depth_range=(0.01, 10.0)), load_info=None)
    image = np.full((24, 32, 3), 90, np.uint8)
    doc = demo.run_on_image(predictor, image, pred.camera, depth=np.where(pred.valid, pred.range, 0),
                            depth_kind="range", output=tmp_path, label="tiny (test)")
    out = capsys.readouterr().out
    assert out.splitlines()[0].startswith("Depth Any Camera -- tiny (test)") and out.count("Depth Any Camera") == 1
    assert (tmp_path / "demo.png").stat().st_size > 5_000 and doc["scale_factor"] == 0.357
    panels = demo._depth_panels(None, None, pred, None, None)
    assert panels[0][1] == "prediction range [m]  (res. scale 0.357*)"
    assert "resolution" in demo.SCALE_NOTE and "multiplied" in demo.SCALE_NOTE


@pytest.mark.parametrize("mask", [0o022, 0o027])
def test_exported_weights_respect_the_umask(tmp_path, mask):
    pytest.importorskip("torch")
    pytest.importorskip("safetensors")
    import dac_models
    from dac_models import infer
    from dac_models.cli import main

    old = os.umask(mask)
    try:
        src = infer.save_model(dac_models.create_model("dac_tiny"), tmp_path / "src" / "tiny.safetensors")
        assert main(["export", str(src), "-o", str(tmp_path / "out" / "w.safetensors")]) == 0
    finally:
        os.umask(old)
    for p in (src, src.with_suffix(".json"), tmp_path / "out" / "w.safetensors", tmp_path / "out" / "w.json"):
        assert p.stat().st_mode & 0o777 == 0o666 & ~mask, p
