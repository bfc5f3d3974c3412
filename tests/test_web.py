"""The web demo's functions without a browser (dac_models.web): predictions with a tiny untrained model, the
camera inputs, every error path's message, the plan cache on repeat, the temporary files' clean-up, the host
warning, the offline settings and the ``dac serve`` command line."""

from __future__ import annotations

import json
import math
import os
import struct
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("torch")
cv2 = pytest.importorskip("cv2")

from dac_models.web import app as webapp  # noqa: E402
from dac_models.web.inputs import (  # noqa: E402
    CAMERA_FILE,
    ESTIMATE,
    MAX_PIXELS,
    PINHOLE,
    WebInputError,
    camera_choices,
    camera_from_file,
    preset_camera,
    read_photo,
)
from dac_models.web.store import TempStore  # noqa: E402

KB200 = "fisheye: Kannala-Brandt 200 deg (the dac demo scene's, square)"
MEI = "fisheye: Mei, KITTI-360 (the authors' sample, 1400x1400)"
PANORAMA = "360 deg panorama: equirectangular (2:1, the dac demo scene's)"


@pytest.fixture(scope="module")
def app(tmp_path_factory):
    a = webapp.DemoApp(random_init="dac_tiny", store=TempStore(tmp_path_factory.mktemp("store")), device="cpu")
    yield a
    a.close()


def _photo(path: Path, w: int = 320, h: int = 240, seed: int = 0) -> Path:
    img = np.random.default_rng(seed).integers(0, 255, (h, w, 3), dtype=np.uint8)
    img = cv2.GaussianBlur(img, (0, 0), 3)
    assert cv2.imwrite(str(path), img)
    return path


def _sample_json(path: Path, image_filename: str = "nowhere.jpg", **extra) -> Path:
    """The authors' sample JSON (demo/input/*_sample.json): cam_params, no image size."""
    path.write_text(json.dumps({"image_filename": image_filename, **extra, "cam_params": {
        "dataset": "nyu", "camera_model": "PINHOLE", "fx": 250.0, "fy": 251.0, "cx": 160.5, "cy": 120.5}}))
    return path


def _png_header(path: Path, w: int, h: int) -> Path:
    """A PNG whose header claims ``w x h`` (no image data needed: the size check reads the header only)."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF)

    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
                     + chunk(b"IDAT", zlib.compress(b"\0" * 64)) + chunk(b"IEND", b""))
    return path


# ------------------------------------------------------------------------------------------ predict
def test_predict_with_the_authors_sample_json_writes_every_download(app, tmp_path):
    photo = _photo(tmp_path / "room.png")
    other = _photo(tmp_path / "other.png", 64, 64)  # the sample names it: its size must NOT be read
    cam_file = _sample_json(tmp_path / "room_sample.json", image_filename=str(other))
    res = app.predict(photo, image_name="room.png", camera=CAMERA_FILE, camera_file=cam_file,
                      camera_file_name="room_sample.json", pitch_deg=5.0, roll_deg=-2.0)
    assert (res.camera.width, res.camera.height) == (320, 240)
    assert math.isclose(res.camera.params["cx"], 160.0) and math.isclose(res.camera.params["fy"], 251.0)
    assert any("stores no image size" in n and "320x240" in n for n in res.notes)
    assert math.isclose(res.pitch_deg, 5.0, abs_tol=1e-9) and math.isclose(res.roll_deg, -2.0, abs_tol=1e-9)
    rng = np.load(res.files["range_npy"])
    assert rng.shape == (240, 320) and rng.dtype == np.float32
    pred = res.prediction
    np.testing.assert_array_equal(rng, np.where(pred.valid, pred.range, np.nan))  # NaN = no depth, as dac predict
    assert np.all(rng[pred.valid] > 0) and np.array_equal(np.isfinite(rng), pred.valid)
    png = cv2.imread(res.files["depth_png"], cv2.IMREAD_UNCHANGED)
    assert png.dtype == np.uint16 and png.shape == (240, 320)
    np.testing.assert_allclose(png[pred.valid] / 1000.0, rng[pred.valid], atol=5e-4 + 1e-6)
    meta = json.loads(Path(res.files["meta"]).read_text())
    assert meta["range_npy"]["invalid"] == "NaN = no depth" and meta["untrained"] is True
    assert meta["camera"]["model"] == "pinhole" and meta["image"] == "room.png"
    assert math.isclose(meta["pitch_deg"], 5.0, abs_tol=1e-9)
    from camgeo import load_ply

    pts, cols = load_ply(res.files["ply"])
    assert len(pts) == int(pred.valid.sum()) and cols is not None
    assert Path(res.downloads[0]).name == "room_range.npy" and len(res.downloads) == 4
    assert res.untrained and "UNTRAINED" in res.summary()


def test_the_point_cloud_is_a_valid_glb_of_the_valid_points(app, tmp_path):
    res = app.predict(_photo(tmp_path / "fish.png", 280, 280), camera=MEI)
    data = Path(res.files["glb"]).read_bytes()
    magic, version, length = struct.unpack("<III", data[:12])
    assert (magic, version, length) == (0x46546C67, 2, len(data))
    n_json, kind = struct.unpack("<II", data[12:20])
    assert kind == 0x4E4F534A
    doc = json.loads(data[20:20 + n_json])
    n_bin, kind = struct.unpack("<II", data[20 + n_json:28 + n_json])
    assert kind == 0x004E4942 and n_bin >= doc["buffers"][0]["byteLength"]
    pred = res.prediction
    assert 0 < pred.valid.sum() < pred.valid.size  # Mei's corners (xi = 2.2) have no ray: no depth
    rng = np.load(res.files["range_npy"])
    assert np.all(np.isnan(rng[~pred.valid])) and np.all(rng[pred.valid] > 0)  # NaN = no depth, as documented
    count = doc["accessors"][0]["count"]
    assert count == int(pred.valid.sum())  # 280 x 280 < VIEW_POINTS: every valid pixel
    pos = np.frombuffer(data[28 + n_json:28 + n_json + 12 * count], np.float32).reshape(-1, 3)
    np.testing.assert_allclose(pos, pred.points[pred.valid] * np.float32([1, -1, -1]), rtol=1e-6)
    assert res.depth_rgb.shape[1] > 256 and res.erp_rgb.ndim == 3  # the colour bar beside the depth


def test_repeat_with_the_same_camera_reuses_model_and_plan(app, tmp_path):
    a = app.predict(_photo(tmp_path / "a.png", seed=1), camera=PINHOLE, fov_deg=71.0)
    b = app.predict(_photo(tmp_path / "b.png", seed=2), camera=PINHOLE, fov_deg=71.0)
    assert b.model_reused and b.plan_cached and b.timings["model"] == 0.0
    assert "cached" in b.summary() and "reused (loaded once per server, in" in b.summary() and b.model_load_s > 0
    assert not a.plan_cached or a.timings["plan"] >= 0  # a first one may be cached by an earlier test's camera
    c = app.predict(_photo(tmp_path / "c.png", seed=3), camera=PINHOLE, fov_deg=72.0)
    assert not c.plan_cached and "built in" in c.summary()
    assert b.timings["plan"] < c.timings["plan"]


def test_warm_up_leaves_no_plan_behind(app):
    dac, _ = app.predictor()
    builds = dac.plans.builds
    assert app.warm_up() > 0 and len(dac.plans) == 0 and dac.plans.builds == builds + 1


def test_presets_fit_the_photo_or_say_why_not():
    cam, notes = preset_camera(PINHOLE, (640, 480), 90.0)
    assert math.isclose(cam.params["fx"], 320.0) and math.isclose(cam.params["cx"], 319.5) and notes == []
    cam, notes = preset_camera(KB200, (512, 512))
    assert cam.width == 512 and "scaled by 0.5" in notes[0]
    with pytest.raises(WebInputError, match="aspect ratios differ"):
        preset_camera(KB200, (640, 480))
    assert preset_camera(PANORAMA, (400, 200))[0].model == "equirectangular"
    with pytest.raises(WebInputError, match="twice as wide as high; the photo is 400x300"):
        preset_camera(PANORAMA, (400, 300))
    assert set(camera_choices()) >= {PINHOLE, KB200, PANORAMA, CAMERA_FILE, ESTIMATE}
    assert any("Mei" in c for c in camera_choices())


# -------------------------------------------------------------------------------------------- errors
def test_unreadable_image(app, tmp_path):
    bad = tmp_path / "holiday.jpg"
    bad.write_bytes(b"this is no jpeg")
    with pytest.raises(WebInputError, match=r"the image 'holiday.jpg' cannot be read: it is not an image file"):
        app.predict(bad, image_name="holiday.jpg")


def test_image_over_the_size_limit_is_refused_from_its_header(tmp_path):
    big = _png_header(tmp_path / "big.png", 10000, 6000)  # 60 MP, no pixel data at all
    with pytest.raises(WebInputError, match=r"'big.png' is 10000x6000 = 60.0 MP; the demo takes photos of up to 50 MP"):
        read_photo(big)
    assert MAX_PIXELS == 50_000_000
    with pytest.raises(WebInputError, match="up to 0.01 MP"):
        read_photo(_photo(tmp_path / "p.png"), max_pixels=10_000)


def test_camera_file_that_does_not_parse(app, tmp_path):
    bad = tmp_path / "calib.yaml"
    bad.write_text("just: some\nyaml: [1, 2]\n")
    with pytest.raises(WebInputError, match=r"^the camera file 'calib.yaml': not a camera format camgeo reads") as e:
        app.predict(_photo(tmp_path / "p.png"), camera=CAMERA_FILE, camera_file=bad, camera_file_name="calib.yaml")
    assert str(tmp_path) not in str(e.value)  # the message names the upload, not the server's path
    with pytest.raises(WebInputError, match="no camera file was uploaded"):
        app.predict(_photo(tmp_path / "p.png"), camera=CAMERA_FILE)


def test_camera_whose_size_does_not_match_the_photo(tmp_path):
    import camgeo

    cam_file = tmp_path / "cam.json"
    camgeo.save_camera(camgeo.Pinhole(width=640, height=480, fx=500, fy=500, cx=319.5, cy=239.5), cam_file)
    with pytest.raises(WebInputError, match=r"'cam.json' describes 640x480 images but the photo 'p.png' is 300x300"):
        camera_from_file(cam_file, (300, 300), photo="p.png")
    cam, notes = camera_from_file(cam_file, (320, 240))  # the same aspect ratio: a resized photo
    assert cam.width == 320 and math.isclose(cam.params["fx"], 250.0) and "scaled by 0.5" in notes[0]


def test_files_naming_other_files_are_refused(tmp_path):
    vins = tmp_path / "config.yaml"
    vins.write_text("%YAML:1.0\nnum_of_cam: 1\ncam0_calib: \"/etc/passwd\"\n")
    with pytest.raises(WebInputError, match="names its cameras' files"):
        camera_from_file(vins, (320, 240), "config.yaml")


def test_bad_angles_and_weights(app, tmp_path):
    p = _photo(tmp_path / "p.png")
    with pytest.raises(WebInputError, match=r"pitch must lie in \[-90, 90\] degrees, got 120"):
        app.predict(p, pitch_deg=120)
    with pytest.raises(WebInputError, match="roll must be a number of degrees"):
        app.predict(p, roll_deg="level")
    with pytest.raises(WebInputError, match="unknown weights '/etc/passwd'; this server offers: random-init:dac_tiny"):
        app.predict(p, weights="/etc/passwd")


def test_released_weights_not_cached_offline_say_how_to_fetch_them(app, tmp_path, monkeypatch):
    from dac_models.weights.hub import HOME_ENV

    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_CACHE", str(tmp_path / "hub"))  # an empty cache, whatever this machine holds
    monkeypatch.setenv(HOME_ENV, str(tmp_path / "home"))
    assert "dac_resnet101.indoor" in app.choices and {"default", "outdoor"} <= set(app.choices)
    with pytest.raises(WebInputError, match=r"the weights 'dac_resnet101.indoor' could not be loaded: .*not in the "
                                            r"Hugging Face cache .*dac download dac_resnet101.indoor"):
        app.predict(_photo(tmp_path / "p.png"), weights="dac_resnet101.indoor")
    assert "dac_resnet101.indoor" not in app._models  # nothing half-loaded is kept: the next try starts afresh


def test_estimate_from_a_fisheye_photo_of_a_room(app, tmp_path):
    import camgeo
    from camgeo.calib._room import render_room_scene
    from camgeo.calib.selfcal import focal_at_centre

    true = camgeo.KannalaBrandt(width=480, height=480, fx=125, fy=125, cx=241.3, cy=236.8, k1=0.004, k2=0.0007,
                                k3=-0.002, k4=0.0002)
    scene = render_room_scene(true, seed=10, yaw=0.7, pitch=0.3, roll=0.05, max_angle=math.radians(95.0))
    photo = tmp_path / "room_fisheye.png"
    assert scene.image.ndim == 2 and cv2.imwrite(str(photo), scene.image)  # grey: read back as RGB
    res = app.predict(photo, camera=ESTIMATE, gravity_auto=True)
    assert res.camera.model == "kannala_brandt"  # started from the image circle, not the pinhole
    assert abs(res.camera.params["fx"] / focal_at_centre(true) - 1) < 0.02
    assert any("estimated from the photo's straight lines, starting from its image circle" in n for n in res.notes)
    assert abs(res.pitch_deg - math.degrees(0.3)) < 1.0 and abs(res.roll_deg - math.degrees(0.05)) < 1.0
    assert any("estimated from the photo's straight lines (confidence" in n for n in res.notes)


def test_estimate_and_auto_gravity_without_lines_say_so(app, tmp_path):
    flat = tmp_path / "flat.png"
    cv2.imwrite(str(flat), np.full((240, 320, 3), 128, np.uint8))
    with pytest.raises(WebInputError, match="the camera could not be estimated from the photo: .*Pick a preset"):
        app.predict(flat, camera=ESTIMATE)
    res = app.predict(flat, camera=PINHOLE, gravity_auto=True, pitch_deg=30)
    assert res.pitch_deg == 0.0 and any("a level camera is assumed" in n for n in res.notes)


def test_the_page_handler_never_raises_and_reads_only_uploads(app, tmp_path, monkeypatch):
    from dac_models.web.ui import handle_predict, upload_path

    outside = _photo(tmp_path / "outside.png")
    status, *rest = handle_predict(app, {"path": str(outside)}, PINHOLE, None, 60, False, 0, 0, app.first)
    assert status.startswith("**Error:**") and "not uploaded to this server" in status and rest == [None] * 4
    up = app.store.uploads / "abc"
    up.mkdir()
    inside = _photo(up / "x.png")
    assert upload_path({"path": str(inside), "orig_name": "mine.png"}, "photo", app) == (str(inside), "mine.png")
    link = up / "link.png"
    link.symlink_to(outside)  # a link out of the uploads does not count as an upload
    with pytest.raises(WebInputError):
        upload_path({"path": str(link)}, "photo", app)
    status, depth, erp, cloud, files = handle_predict(app, {"path": str(inside)}, PINHOLE, None, 60, False, 0, 0,
                                                      app.first)
    assert "Done in" in status and depth.ndim == 3 and cloud.endswith(".glb") and len(files) == 4
    monkeypatch.setattr(app, "predict", lambda *a, **k: (_ for _ in ()).throw(RuntimeError("boom")))
    status, *rest = handle_predict(app, {"path": str(inside)}, PINHOLE, None, 60, False, 0, 0, app.first)
    assert status.startswith("**Error:** the prediction failed (RuntimeError: boom)") and "Traceback" not in status


# ------------------------------------------------------------------------------------------ clean-up
def test_uploads_and_results_are_swept_after_an_hour_and_removed_at_exit(tmp_path):
    store = TempStore(tmp_path / "s", max_age_s=3600)
    old, new = store.new_result_dir(), store.new_result_dir()
    (old / "a_range.npy").write_bytes(b"x")
    up = store.uploads / "hash"
    up.mkdir()
    (up / "photo.png").write_bytes(b"x")
    hour_ago = time.time() - 3700
    for p in (old / "a_range.npy", old, up / "photo.png", up):
        os.utime(p, (hour_ago, hour_ago))
    (new / "b.npy").write_bytes(b"y")
    assert store.sweep() == 2
    assert not old.exists() and not up.exists() and (new / "b.npy").exists()
    store.close()
    assert not store.root.exists() and store.closed


# ------------------------------------------------------------------------------------- server, CLI
def test_host_warning_and_offline_environment(monkeypatch):
    from dac_models.web.server import host_warning, offline_environment

    assert host_warning("127.0.0.1") is None and host_warning("localhost") is None
    msg = host_warning("0.0.0.0", 8080)
    assert msg and "--host 0.0.0.0" in msg and "port 8080" in msg and "no login" in msg
    monkeypatch.setenv("GRADIO_ANALYTICS_ENABLED", "True")
    monkeypatch.setenv("NO_PROXY", "example.org")
    monkeypatch.setenv("GRADIO_SHARE", "True")
    offline_environment()
    assert os.environ["GRADIO_ANALYTICS_ENABLED"] == "False" and "GRADIO_SHARE" not in os.environ
    assert os.environ["NO_PROXY"].split(",")[:2] == ["example.org", "127.0.0.1"]


def test_dac_serve_command_line(capsys):
    from dac_models.cli.app import main

    with pytest.raises(SystemExit) as e:
        main(["serve", "--help"])
    assert e.value.code == 0 and "--host" in capsys.readouterr().out
    with pytest.raises(SystemExit) as e:
        main(["serve", "--port", "0"])
    assert e.value.code == 2 and "--port must lie in [1, 65535], got 0" in capsys.readouterr().err


def test_dac_serve_stops_on_sigint_even_when_started_with_it_ignored(tmp_path):
    """A non-interactive shell starts background jobs (``dac serve &``) with SIGINT ignored; Python then
    installs no KeyboardInterrupt and the server used to ignore ``kill -INT`` (the browser test hung that
    way when the suite ran in the background).  Also: SIGUSR1 prints every thread's stack and serves on."""
    import signal

    from web_server import WebServer, free_port

    pytest.importorskip("gradio")
    srv = WebServer(["--random-init", "dac_tiny", "--port", str(free_port())], tmp_path, sigint_ignored=True)
    try:
        root = Path(srv.wait_for(r"uploads and results in (\S+)", timeout=120).group(1))
        assert root.is_dir()
        srv.proc.send_signal(signal.SIGUSR1)
        srv.wait_for(r"most recent call first", timeout=10)  # faulthandler's dump of the threads
        assert srv.proc.poll() is None  # ... and it serves on
    finally:
        code = srv.stop()  # SIGINT; killed (None) after 30 s
    log = "".join(srv.log)
    assert code == 0, log
    assert "dac serve: stopped; uploads and results removed" in log
    assert not root.exists() and "Traceback" not in log


_KILL_INT_ON_READY = """
import os, signal, sys, threading
signal.signal(signal.SIGINT, signal.SIG_IGN)  # how a background job of a script starts
from dac_models.web import app as webapp
from dac_models.web.server import serve
close = webapp.DemoApp.close

def close_after_a_second_ctrl_c(self):  # Ctrl-C again while the server cleans up
    os.kill(os.getpid(), signal.SIGINT)
    close(self)
    print("uploads removed:", not self.store.root.exists(), flush=True)

webapp.DemoApp.close = close_after_a_second_ctrl_c
stop = threading.Event()
timer = threading.Timer(30, stop.set)  # what ends serve when the SIGINT is lost
timer.daemon = True
timer.start()
code = serve(random_init="dac_tiny", port=int(sys.argv[1]), preload=False, stop=stop,
             on_ready=lambda url: os.kill(os.getpid(), signal.SIGINT))
print("returned", code, "after", "the timer" if stop.is_set() else "SIGINT", flush=True)
"""


def test_kill_int_as_soon_as_the_address_is_printed_stops_the_server(tmp_path):
    """The stop handlers are in place before the address is printed: a ``kill -INT`` sent the moment it
    appears (here by ``on_ready``, SIGINT ignored as in a background job) stops the server.  It used to be
    lost when it came before ``serve`` began to wait (the SIGINT test above failed that way under load).
    A second Ctrl-C during the clean-up is reported and does not interrupt it."""
    import subprocess
    import sys

    from web_server import free_port, server_env

    pytest.importorskip("gradio")
    run = subprocess.run([sys.executable, "-c", _KILL_INT_ON_READY, str(free_port())], env=server_env(tmp_path),
                         capture_output=True, text=True, timeout=180)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "returned 0 after SIGINT" in run.stdout, run.stdout + run.stderr[-3000:]
    assert "uploads removed: True" in run.stdout and "dac serve: stopped; uploads and results removed" in run.stdout
    assert "dac serve: stopping already; removing the uploads and results" in run.stderr
