"""Every subcommand of ``camgeo`` and ``dac`` with bad arguments (issue 15: CLIs).

Each case asserts the documented outcome: exactly one line on stderr, exit status 2 for
a usage error and 1 for an error while running, never a traceback; ``--debug`` shows
the traceback.  Most cases call ``main([...])`` in-process (fast); a few go through a
subprocess as a user would.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Callable, List, Sequence, Tuple

import numpy as np
import pytest

import camgeo

cv2 = pytest.importorskip("cv2")


def call(main: Callable[[List[str]], int], argv: Sequence[str], capsys: pytest.CaptureFixture) -> Tuple[int, str]:
    """``(exit status, stderr)`` of ``main(argv)``; argparse's SystemExit counts as a status."""
    capsys.readouterr()
    try:
        rc = main([str(a) for a in argv])
    except SystemExit as exc:
        rc = exc.code if isinstance(exc.code, int) else 1
    err = capsys.readouterr().err
    return rc, err


def assert_one_line(rc: int, err: str, want_rc: int, want: str, argv: Sequence[str]) -> None:
    """Exactly one non-empty stderr line holding ``want`` (or one of its ``|``-separated parts)."""
    lines = err.strip("\n").split("\n")
    assert rc == want_rc, f"{list(map(str, argv))}: exit {rc}, wanted {want_rc}; stderr: {err!r}"
    assert "Traceback" not in err, f"{argv}: traceback on stderr: {err}"
    assert len(lines) == 1 and lines[0], f"{list(map(str, argv))}: stderr is not one line: {err!r}"
    assert any(w.lower() in err.lower() for w in want.split("|")), f"{list(map(str, argv))}: {want!r} not in {err!r}"


# ------------------------------------------------------------------- camgeo
@pytest.fixture(scope="module")
def files(tmp_path_factory: pytest.TempPathFactory) -> dict:
    d = tmp_path_factory.mktemp("cli_errors")
    cam = camgeo.Pinhole(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5)
    camgeo.save_camera(cam, d / "cam.json")
    big = {"format": "camgeo-camera/1", "model": "pinhole", "width": 1 << 20, "height": 1 << 20,
           "params": {"fx": 500.0, "fy": 500.0, "cx": 1000.0, "cy": 1000.0}}
    (d / "big.json").write_text(json.dumps(big))
    (d / "bad.json").write_text('{"format": "camgeo-camera/1",\n"model": }')
    cv2.imwrite(str(d / "img.png"), np.full((48, 64, 3), 128, np.uint8))
    cv2.imwrite(str(d / "small.png"), np.zeros((10, 10), np.uint8))
    (d / "a_file").write_text("x")
    (d / "folder").mkdir()
    return {k: d / v for k, v in (("cam", "cam.json"), ("big", "big.json"), ("bad", "bad.json"), ("img", "img.png"),
                                  ("small", "small.png"), ("file", "a_file"), ("dir", "folder"), ("root", "."))}


def camgeo_cases(f: dict) -> List[Tuple[List[object], int, str]]:
    cam, img, out = f["cam"], f["img"], f["root"] / "out"
    warp = ["warp", img, "--from", cam, "--to", "erp"]
    return [
        # usage errors: exit 2
        ([], 2, "required"),
        (["bogus"], 2, "invalid choice"),
        (["info"], 2, "CAMERA"),
        (["info", cam, "--example", "nyu_pinhole"], 2, "not both"),
        (["info", "--no-such-flag"], 2, "unrecognized"),
        (["info", cam, "--image-size", "axb"], 2, "--image-size"),
        (["convert", cam], 2, "-o"),
        (["convert", cam, "--to", "bogus", "-o", out / "x.json"], 2, "bogus"),
        (["convert", cam, "--to", "pinhole", "--fov-deg", "nan", "-o", out / "x.json"], 2, "--fov-deg"),
        (["convert", cam, "--to", "pinhole", "--max-angle-deg", "-5", "-o", out / "x.json"], 2, "--max-angle-deg"),
        (["convert", cam, "--to", "pinhole", "--samples", "-3", "-o", out / "x.json"], 2, "--samples"),
        (["convert", cam, "--fov-deg", "90", "-o", f["root"] / "y.json"], 2, "--fov-deg"),
        ([*warp, "-o", f["root"] / "o.zzz"], 2, "extension"),
        ([*warp, "--erp-height", "100000000", "-o", f["root"] / "o.png"], 2, "--erp-height"),
        ([*warp, "--erp-height", "-1", "-o", f["root"] / "o.png"], 2, "--erp-height"),
        ([*warp, "--pitch-deg", "nan", "-o", f["root"] / "o.png"], 2, "--pitch-deg"),
        ([*warp, "--size", "0x5", "-o", f["root"] / "o.png"], 2, "--size"),
        (["warp", img, "--from", cam, "--to", cam, "--size", "10x10", "-o", f["root"] / "o.png"], 2, "--size"),
        (["warp", img, "--to", "erp", "-o", f["root"] / "o.png"], 2, "--from"),
        (["rays", cam, "-o", f["root"] / "rays.txt"], 2, ".npz"),
        (["rays", cam], 2, "-o"),
        (["examples", "extra"], 2, "unrecognized"),
        (["calibrate", img, "-o", out / "c.yaml"], 2, "--board"),
        (["calibrate", img, "--board", "charuco:8x6", "-o", out / "c.yaml"], 2, "--board"),
        (["calibrate", img, "--board", "nonsense", "-o", out / "c.yaml"], 2, "--board"),
        (["calibrate", img, "--board", "chessboard:9x6:0.025", "--holdout", "1.5", "-o", f["root"] / "c.yaml"], 2,
         "--holdout"),
        # errors while running: exit 1
        (["info", f["root"] / "missing.json"], 1, "missing.json"),
        (["info", f["dir"]], 1, "folder"),
        (["info", f["bad"]], 1, "bad.json"),
        (["info", "--example", "nosuch"], 1, "nosuch"),
        (["info", cam, "--plot", f["file"] / "p.png"], 1, "not a folder"),
        (["convert", cam, "-o", f["root"] / "nodir" / "x.json"], 1, "does not exist"),
        (["convert", cam, "-o", f["file"] / "x.json"], 1, "not a folder"),
        (["convert", cam, "-o", f["dir"]], 1, "is a folder"),
        (["warp", f["root"] / "missing.png", "--from", cam, "--to", "erp", "-o", f["root"] / "o.png"], 1, "missing"),
        ([*warp, "-o", f["root"] / "nodir" / "o.png"], 1, "does not exist"),
        ([*warp, "-o", f["dir"]], 2, "extension"),
        (["warp", f["small"], "--from", cam, "--to", "erp", "-o", f["root"] / "o.png"], 1, "10x10"),
        (["warp", img, "--from", cam, "--to", f["big"], "-o", f["root"] / "o.png"], 1, "limit"),
        (["warp", f["dir"], "--from", cam, "--to", "erp", "-o", f["root"] / "o.png"], 1, "no images"),
        (["warp", img, "--from", f["dir"], "--to", "erp", "-o", f["root"] / "o.png"], 1, "folder"),
        (["rays", f["big"], "-o", f["root"] / "rays.npz"], 1, "limit"),
        (["rays", cam, "-o", f["root"] / "nodir" / "rays.npz"], 1, "does not exist"),
        (["calibrate", f["root"] / "missing.png", "--board", "chessboard:9x6:0.025", "-o", f["root"] / "c.yaml"], 1,
         "missing.png"),
        (["calibrate", img, "--board", "chessboard:9x6:0.025", "-o", f["root"] / "c.yaml"], 1, "no chessboard found"),
        (["calibrate", f["file"], "--board", "chessboard:9x6:0.025", "-o", f["root"] / "c.yaml"], 1, "a_file"),
        (["calibrate", img, "--board", "chessboard:9x6:0.025", "-o", f["file"] / "c.yaml"], 1, "not a folder"),
    ]


def check_every_subcommand(build_parser: Callable, main: Callable, cases: list, capsys: pytest.CaptureFixture) -> None:
    """Every subcommand of the parser has a case; every case fails with its code and one line."""
    commands = {c for argv, _, _ in cases for c in argv[:1] if isinstance(c, str)}
    subparsers = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(subparsers.choices) <= commands, "every subcommand needs a bad-argument case"
    for argv, want_rc, want in cases:
        rc, err = call(main, argv, capsys)
        assert_one_line(rc, err, want_rc, want, argv)


def test_camgeo_every_subcommand_bad_arguments(files: dict, capsys: pytest.CaptureFixture) -> None:
    from camgeo.cli import build_parser, main

    check_every_subcommand(build_parser, main, camgeo_cases(files), capsys)
    assert not (files["root"] / "o.zzz").exists()


def test_camgeo_unwritable_folder_named(files: dict, capsys: pytest.CaptureFixture, tmp_path: Path) -> None:
    if os.geteuid() == 0:
        pytest.skip("root may write anywhere")
    from camgeo.cli import main

    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        for argv in (["convert", files["cam"], "-o", ro / "x.json"],
                     ["warp", files["img"], "--from", files["cam"], "--to", "erp", "-o", ro / "o.png"]):
            rc, err = call(main, argv, capsys)
            assert_one_line(rc, err, 1, "permission denied", argv)
    finally:
        ro.chmod(0o700)


def test_camgeo_debug_shows_the_traceback(files: dict, capsys: pytest.CaptureFixture) -> None:
    from camgeo.cli import CLIError, main

    with pytest.raises(CLIError, match="missing.json"):
        main(["--debug", "info", str(files["root"] / "missing.json")])


def _run(*argv: object) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *map(str, argv)], capture_output=True, text=True, timeout=300)


def test_camgeo_subprocess_one_line(files: dict) -> None:
    p = _run("camgeo", "warp", files["img"], "--from", files["cam"], "--to", "erp", "-o", files["root"] / "o.zzz")
    assert_one_line(p.returncode, p.stderr, 2, "extension", ["warp", "o.zzz"])
    p = _run("camgeo", "info", files["bad"])
    assert_one_line(p.returncode, p.stderr, 1, "bad.json", ["info", "bad.json"])
    p = _run("camgeo", "--debug", "info", files["root"] / "missing.json")
    assert p.returncode == 1 and "Traceback" in p.stderr


# ---------------------------------------------------------------------- dac
@pytest.fixture(scope="module")
def dac_files(files: dict, tmp_path_factory: pytest.TempPathFactory) -> dict:
    torch = pytest.importorskip("torch")
    import dac_models
    from dac_models.weights.checkpoint import save_model

    d = tmp_path_factory.mktemp("dac_cli_errors")
    torch.manual_seed(0)
    model = dac_models.create_model("dac_tiny")
    weights = save_model(model, d / "w" / "tiny.safetensors")
    with torch.no_grad():
        next(model.parameters()).fill_(float("nan"))
    nan_weights = save_model(model, d / "nan" / "tiny.safetensors")
    (d / "bad.yaml").write_text("base: tiny_cpu\ntrain: {steps: [1, 2\n")
    (d / "not_a_mapping.yaml").write_text("- 1\n- 2\n")
    return {**files, "weights": weights, "nan_weights": nan_weights, "bad_yaml": d / "bad.yaml",
            "list_yaml": d / "not_a_mapping.yaml", "d": d}


def dac_cases(f: dict) -> List[Tuple[List[object], int, str]]:
    import torch

    img, cam, w = f["img"], f["cam"], f["weights"]
    pred = ["predict", img, "--camera", cam, "--weights", w]
    out = f["d"] / "out"
    train = ["train", "--config", "tiny_cpu"]
    cases: List[Tuple[List[object], int, str]] = [
        # usage errors: exit 2
        ([], 2, "required"),
        (["bogus"], 2, "invalid choice"),
        (["predict"], 2, "required"),
        ([*pred, "-o", out, "--png-scale", "-1"], 2, "--png-scale"),
        ([*pred, "-o", out, "--png-scale", "nan"], 2, "--png-scale"),
        ([*pred, "-o", out, "--pitch-deg", "inf"], 2, "--pitch-deg"),
        # the flag named, its limit in the flag's unit (issue 28, item 6)
        ([*pred, "-o", out, "--pitch-deg", "200"], 2, "--pitch-deg must lie in [-90, 90] degrees, got 200"),
        ([*pred, "-o", out, "--roll-deg", "-90.5"], 2, "--roll-deg must lie in [-90, 90] degrees"),
        ([*pred, "-o", out, "--batch-size", "0"], 2, "--batch-size must lie in [1,"),
        ([*pred, "-o", out, "--fps", "-1"], 2, "--fps must be a finite number > 0"),
        ([*pred, "-o", out, "--preview-range", "nan", "3"], 2, "--preview-range must be finite"),
        ([*pred, "-o", out, "--preview-range", "5", "1"], 1, "--preview-range needs NEAR < FAR"),
        (["demo", "--seed", "-1", "-o", out], 2, "--seed must lie in [0,"),
        (["demo", "--image", img, "--camera", cam, "--pitch-deg", "200", "-o", out], 2,
         "--pitch-deg must lie in [-90, 90] degrees"),
        (["demo", "--image", f["dir"], "--camera", cam, "-o", out], 1, "folder' is a folder, not an image file"),
        (["demo", "--image", img, "--camera", cam, "--depth", f["dir"], "-o", out], 1, "is a folder, not a ground-truth"),
        (["demo", "--image", f["root"] / "missing.png", "--camera", cam, "-o", out], 1, "missing.png' does not exist"),
        ([*pred, "-o", out, "--device", "bogus"], 2, "--device 'bogus'"),
        ([*pred, "-o", out, "--precision", "fp8"], 2, "--precision"),
        # what the exported-graph runtime cannot do, refused by the flags that ask for it
        ([*pred, "-o", out, "--runtime", "onnx", "--gravity", "auto"], 2, "--gravity auto"),
        ([*pred, "-o", out, "--runtime", "openvino", "--precision", "bf16"], 2, "--precision bf16"),
        ([*pred, "-o", out, "--runtime", "onnx", "--device", "cuda"], 2, "--device cuda"),
        ([*pred, "-o", out, "--runtime", "tensorrt"], 2, "--runtime"),
        ([*pred, "-o", out, "--graph-dir", f["d"] / "g"], 2, "--graph-dir applies to --runtime onnx"),
        (["serve", "--port", "0"], 2, "--port"),
        (["serve", "--port", "70000"], 2, "--port"),
        (["serve", "--max-megapixels", "-1"], 2, "--max-megapixels"),
        (["serve", "--device", "bogus"], 2, "--device"),
        (["demo", "--size", "huge"], 2, "--size"),
        (["demo", "--device", "bogus", "-o", out], 2, "--device"),
        (["demo", "--image", img, "--camera", cam, "--depth-scale", "nan", "-o", out], 2, "--depth-scale"),
        (["demo", "--image", img, "--camera", cam, "--max-depth", "-3", "-o", out], 2, "--max-depth"),
        (["models", "--bogus"], 2, "unrecognized"),
        (["download"], 2, "NAME"),
        (["export"], 2, "checkpoint"),
        (["export", w, "-o", f["d"] / "x.pt"], 2, ".safetensors"),
        (["train"], 2, "--config"),
        (["train", "--config", f["bad_yaml"], "--print-config"], 2, "not valid YAML"),
        (["train", "--config", f["list_yaml"], "--print-config"], 2, "mapping"),
        (["train", "--config", "no_such_preset"], 2, "unknown preset"),
        ([*train, "--set", "nokey"], 2, "KEY=VALUE"),
        ([*train, "--set", "optim.nope=1", "--print-config"], 2, "optim.nope"),
        ([*train, "--steps", "0"], 2, "--steps"),
        (["eval"], 2, "nothing to do"),
        (["eval", "--bogus"], 2, "unrecognized"),
        (["eval", "--reports", f["root"] / "missing.json"], 2, "missing.json"),  # eval: arguments naming no file
        # errors while running: exit 1
        (["predict", img, "--camera", f["root"] / "missing.json", "-o", out], 1, "missing.json"),
        (["predict", img, "--camera", f["dir"], "-o", out], 1, "folder"),
        (["predict", f["root"] / "missing.png", "--camera", cam, "--weights", w, "-o", out], 1, "missing.png"),
        ([*pred, "-o", f["file"]], 1, "not a folder"),
        ([*pred, "-o", f["file"] / "sub"], 1, "not a folder"),
        (["predict", img, "--camera", cam, "--weights", f["d"] / "none.safetensors", "-o", out], 1, "none"),
        (["predict", img, "--camera", cam, "--weights", f["nan_weights"], "-o", out], 1, "NaN"),
        (["demo", "--random-init", "-o", f["file"]], 1, "not a folder"),
        # refused before any network access (the test environment may set HF_HUB_OFFLINE)
        (["download", "no_such_model"], 1, "no_such_model|HF_HUB_OFFLINE"),
        (["export", f["d"] / "missing_run"], 1, "missing_run"),
        (["export", w, "-o", f["file"] / "x.safetensors"], 1, "not a folder"),
        (["export", f["nan_weights"], "-o", f["d"] / "e" / "x.safetensors"], 1, "NaN"),
        ([*train, "--out-dir", f["file"]], 1, "not a folder"),
        ([*train, "--out-dir", f["file"] / "run"], 1, "not a folder"),
    ]
    if not torch.cuda.is_available():
        cases += [
            ([*pred, "-o", out, "--device", "cuda"], 1, "CUDA is not available"),
            ([*train, "--set", "train.device=cuda", "--out-dir", f["d"] / "run"], 1, "CUDA is not available"),
        ]
    return cases


def test_dac_every_subcommand_bad_arguments(dac_files: dict, capsys: pytest.CaptureFixture) -> None:
    from dac_models.cli import build_parser, main

    check_every_subcommand(build_parser, main, dac_cases(dac_files), capsys)
    assert not (dac_files["d"] / "out").exists(), "nothing is written when the arguments are bad"


def test_dac_debug_shows_the_traceback(dac_files: dict) -> None:
    from dac_models.cli import CLIError, main

    with pytest.raises(CLIError, match="missing.json"):
        main(["--debug", "predict", str(dac_files["img"]), "--camera", str(dac_files["root"] / "missing.json"),
              "-o", str(dac_files["d"] / "o")])
    with pytest.raises(Exception, match="not valid YAML"):  # the UsageError, its cause chained
        main(["--debug", "train", "--config", str(dac_files["bad_yaml"])])


def test_dac_subprocess_one_line(dac_files: dict) -> None:
    p = _run("dac_models.cli", "predict", dac_files["img"], "--camera", dac_files["cam"], "--weights",
             dac_files["weights"], "-o", dac_files["d"] / "o", "--device", "bogus")
    assert_one_line(p.returncode, p.stderr, 2, "--device", ["predict", "--device", "bogus"])
    p = _run("dac_models.cli", "train", "--config", dac_files["bad_yaml"])
    assert_one_line(p.returncode, p.stderr, 2, "not valid YAML", ["train", "bad.yaml"])
