"""The web demo end to end in a real browser: Playwright (Python) drives headless Chromium -- the system's package,
launched by its executable path -- against ``dac serve`` on 127.0.0.1 and a free port.

It uploads a photo (a rendered 200 deg fisheye room) and its camera as the authors' sample JSON (no image size:
the page must say the photo's size is used), clicks Predict, waits for the depth image, downloads the range
``.npy`` and checks its shape; predicts again and sees the cached plan; uploads an unreadable image and sees the
message in the page; predicts once more (the server kept serving); checks that the page made no request beyond
127.0.0.1; stops the server with Ctrl-C (SIGINT) and checks that it exits 0 and removes its uploads and results.

``DAC_WEB_SCREENSHOT=1`` (or a file path) runs it with the shipped default model and saves the docs screenshot
(``docs/images/web_demo.png`` for ``1``).  Without Chromium the test is skipped with the reason
(``.ci/setup`` installs it where apt-get is available).
"""

from __future__ import annotations

import json
import math
import os
import shutil
from pathlib import Path
from typing import Iterator, Optional

import numpy as np
import pytest
from web_server import ROOT, WebServer, free_port

CAMERA_FILE = "camera file (upload it below)"


def _chromium() -> Optional[str]:
    for c in (os.environ.get("DAC_CHROMIUM"), "/usr/bin/chromium", shutil.which("chromium"),
              shutil.which("chromium-browser"), shutil.which("google-chrome")):
        if c and os.path.isfile(c) and os.access(c, os.X_OK):
            return c
    return None


pytest.importorskip("gradio", reason="the web demo needs Gradio: pip install 'camgeo-dac[web]'")
pytest.importorskip("playwright.sync_api", reason="the browser test needs Playwright (Python): the test extra has it")
CHROMIUM = _chromium()
pytestmark = pytest.mark.skipif(
    CHROMIUM is None, reason="no Chromium executable (/usr/bin/chromium, chromium, chromium-browser, google-chrome or "
                             "$DAC_CHROMIUM): install it with `apt-get install chromium` (.ci/setup does as root)")


def _sample_json(path: Path, cam_params: dict) -> Path:
    """The authors' sample JSON (their demo/input/*_sample.json): ``cam_params`` and no image size."""
    path.write_text(json.dumps({"image_filename": "fisheye_room.png", "cam_params": {
        "dataset": "scannetpp", "camera_model": "OPENCV_FISHEYE", **cam_params}}))
    return path


def _scene(tmp: Path, render: bool) -> tuple:
    """A 320x320 photo of a 200 deg fisheye and its camera as the authors' sample JSON (no image size).

    ``render``: a rendered room (the screenshot; needs torch), else a smooth random picture (NumPy and OpenCV).
    """
    import cv2

    ex = json.loads((ROOT / "camgeo/examples/kb_fisheye_200.json").read_text())["params"]
    s = 320 / 1024  # the example is 1024x1024; DAC's cx, cy count from the pixel corner (+0.5)
    params = {"fl_x": ex["fx"] * s, "fl_y": ex["fy"] * s, "cx": (ex["cx"] + 0.5) * s, "cy": (ex["cy"] + 0.5) * s,
              **{k: ex[k] for k in ("k1", "k2", "k3", "k4")}}
    pitch = 0.0
    if render:
        import camgeo
        from dac_models.data.render import render_view

        cam = camgeo.KannalaBrandt(width=320, height=320, fx=params["fl_x"], fy=params["fl_y"], cx=params["cx"] - 0.5,
                                   cy=params["cy"] - 0.5, k1=ex["k1"], k2=ex["k2"], k3=ex["k3"], k4=ex["k4"])
        view = render_view(cam, seed=1, kind="indoor", max_pitch=math.radians(10), max_roll=math.radians(3))
        image, pitch = view.image, view.sample.pitch
    else:
        image = cv2.GaussianBlur(np.random.default_rng(0).integers(0, 255, (320, 320, 3), dtype=np.uint8), (0, 0), 4)
    photo = tmp / "fisheye_room.png"
    assert cv2.imwrite(str(photo), np.ascontiguousarray(image[..., ::-1]))
    return photo, _sample_json(tmp / "fisheye_room_sample.json", params), (320, 320), pitch


@pytest.fixture
def server(tmp_path) -> Iterator[tuple]:
    shot = os.environ.get("DAC_WEB_SCREENSHOT", "")
    weights = ["--weights", "default"] if shot else ["--random-init", "dac_tiny"]
    srv = WebServer([*weights, "--port", str(free_port())], tmp_path)
    try:
        yield srv, shot  # starting: the test prepares its files and the browser meanwhile
    finally:
        srv.stop()  # even when the test failed: the server never outlives it


def _predict_and_wait(page, text: str, timeout: float = 90_000) -> None:
    from playwright.sync_api import expect

    page.get_by_role("button", name="Predict").click()
    expect(page.locator("#dac-status")).to_contain_text(text, timeout=timeout)
    if os.environ.get("DAC_WEB_SCREENSHOT"):  # the times quoted in docs/dac/web.md (pytest -s shows them)
        print(page.locator("#dac-status").inner_text(), flush=True)


def test_predict_download_error_and_ctrl_c_in_a_real_browser(server, tmp_path):
    from playwright import sync_api

    srv, shot = server
    photo, sample, (w, h), pitch = _scene(tmp_path, render=bool(shot))
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n but nothing after the signature")
    hosts: set = set()
    with sync_api.sync_playwright() as p:
        # WebGL (software, SwiftShader) only for the screenshot: the point cloud's render loop costs CPU
        webgl = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader"] if shot else ["--disable-gpu"]
        # no test may reach a real host: Chromium's own services (accounts, autofill) looked up Google's hosts,
        # so it resolves nothing but 127.0.0.1 (the page's address, an IP, needs no lookup anyway)
        offline = ["--host-resolver-rules=MAP * ~NOTFOUND, EXCLUDE 127.0.0.1", "--disable-background-networking",
                   "--disable-component-update", "--disable-sync", "--no-first-run"]
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True,
                                    args=["--no-sandbox", "--disable-dev-shm-usage", *offline, *webgl])
        try:
            page = browser.new_page(viewport={"width": 1400, "height": 1000}, accept_downloads=True)
            page.on("request", lambda r: hosts.add(r.url.split("/")[2]))
            url = srv.wait_for(r"running at (http://127\.0\.0\.1:\d+/)", timeout=120).group(1)
            root = Path(srv.wait_for(r"uploads and results in (\S+)", timeout=10).group(1))
            page.goto(url, wait_until="domcontentloaded")
            page.locator("#dac-image input[type=file]").set_input_files(str(photo))
            page.locator("#dac-camera-file input[type=file]").set_input_files(str(sample))
            sync_api.expect(page.locator("#dac-camera input")).to_have_value(CAMERA_FILE, timeout=30_000)
            if shot:
                pitch_box = page.locator("#dac-pitch input[type=number]")
                pitch_box.fill(f"{math.degrees(pitch):.1f}")
                pitch_box.press("Enter")
            _predict_and_wait(page, "Done in")
            status = page.locator("#dac-status").inner_text()
            assert f"stores no image size: the photo's size, {w}x{h}, is used" in status
            assert "plan: built in" in status
            sync_api.expect(page.locator("#dac-depth img")).to_be_visible()
            sync_api.expect(page.locator("#dac-erp img")).to_be_visible()
            with page.expect_download() as info:
                page.locator("#dac-files a[download$='_range.npy']").click()
            npy = tmp_path / "downloaded_range.npy"
            info.value.save_as(npy)
            rng = np.load(npy)
            assert rng.shape == (h, w) and rng.dtype == np.float32 and np.all(rng[np.isfinite(rng)] > 0)
            assert np.isfinite(rng).any()
            if shot:
                page.wait_for_timeout(3000)  # the point cloud's viewer draws
                out = ROOT / "docs/images/web_demo.png" if shot == "1" else Path(shot)
                page.screenshot(path=str(out), full_page=True)
            _predict_and_wait(page, "plan: cached: reused")  # the same camera again: the plan is not rebuilt
            page.locator("#dac-image input[type=file]").set_input_files(str(bad))
            _predict_and_wait(page, "Error:")
            assert "the image 'broken.png' cannot be read" in page.locator("#dac-status").inner_text()
            page.locator("#dac-image input[type=file]").set_input_files(str(photo))
            _predict_and_wait(page, "Done in")  # the server kept serving
        finally:
            browser.close()
    assert hosts == {url.split("/")[2]}, f"the page reached beyond the demo server: {sorted(hosts)}"
    assert root.is_dir()
    code = srv.stop()
    if shot:
        print("".join(srv.log), flush=True)
    assert code == 0, "".join(srv.log)  # Ctrl-C stops it cleanly ...
    assert not root.exists()  # ... and removes the uploads and results
    assert "Traceback" not in "".join(srv.log)
