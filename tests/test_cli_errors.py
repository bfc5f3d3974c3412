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
    lines = err.strip("\n").split("\n")
    assert rc == want_rc, f"{list(map(str, argv))}: exit {rc}, wanted {want_rc}; stderr: {err!r}"
    assert "Traceback" not in err, f"{argv}: traceback on stderr: {err}"
    assert len(lines) == 1 and lines[0], f"{list(map(str, argv))}: stderr is not one line: {err!r}"
    assert want.lower() in err.lower(), f"{list(map(str, argv))}: {want!r} not in {err!r}"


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
    ]


def test_camgeo_every_subcommand_bad_arguments(files: dict, capsys: pytest.CaptureFixture) -> None:
    from camgeo.cli import build_parser, main

    cases = camgeo_cases(files)
    commands = {c for argv, _, _ in cases for c in argv[:1] if isinstance(c, str)}
    subparsers = next(a for a in build_parser()._actions if a.dest == "command")
    assert set(subparsers.choices) <= commands, "every subcommand needs a bad-argument case"
    for argv, want_rc, want in cases:
        rc, err = call(main, argv, capsys)
        assert_one_line(rc, err, want_rc, want, argv)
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
