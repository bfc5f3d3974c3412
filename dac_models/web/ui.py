"""The Gradio page of the web demo, built from :class:`~dac_models.web.app.DemoApp`.

The page converts what the browser sends and shows what comes back; everything else is the app's.
The Predict event takes the browser's values raw (``preprocess=False``): the photo and the camera file
are used only when they are files inside this server's own upload folder
(:meth:`~dac_models.web.store.TempStore.owns_upload`), choices are checked against the server's lists,
and every error is a message in the page (an unexpected one is logged on the server's console with its
traceback, and the page says only its type and message).

Element ids for scripts and tests: ``dac-image``, ``dac-camera``, ``dac-camera-file``, ``dac-fov``,
``dac-auto``, ``dac-pitch``, ``dac-roll``, ``dac-weights``, ``dac-predict`` (the button "Predict"),
``dac-status``, ``dac-depth``, ``dac-erp``, ``dac-cloud``, ``dac-files``.
"""

from __future__ import annotations

import logging
import os
import sys
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

from .app import DemoApp
from .inputs import CAMERA_FILE, EXIF, WebInputError, camera_choices

__all__ = ["build_ui", "launch_kwargs", "CAMERA_FILE_TYPES", "upload_path", "handle_predict"]

#: What the camera-file input accepts.
CAMERA_FILE_TYPES = [".json", ".yaml", ".yml", ".txt", ".xml", ".cfg", ".bin"]

_LOG = logging.getLogger("dac_models.web")

_INTRO = """# Depth Any Camera -- metric depth for any camera
Drop a photo, say which camera took it (a camera file in any format camgeo reads, a preset, or an estimate
from the photo's straight lines), press **Predict**: metric range (distance along each pixel's ray, metres),
the ERP patch the network saw, a 3-D point cloud and the files. Everything stays on this machine."""


def upload_path(value: Any, what: str, app: DemoApp) -> Tuple[Optional[str], Optional[str]]:
    """``(server path, the user's file name)`` of a file value the browser sent, or ``(None, None)`` when empty.

    Raises:
        WebInputError: the value names a file outside this server's uploads (the server reads no other path).
    """
    if value in (None, "", [], {}):
        return None, None
    if isinstance(value, list):
        value = value[0]
    path = value.get("path") if isinstance(value, dict) else value
    if not isinstance(path, str) or not app.store.owns_upload(path):
        raise WebInputError(f"the {what} was not uploaded to this server (only its own uploads are read): upload it "
                            "again")
    name = value.get("orig_name") if isinstance(value, dict) else None
    return path, str(name) if name else Path(path).name


def handle_predict(app: DemoApp, image: Any, camera: Any, camera_file: Any, fov_deg: Any, auto: Any, pitch: Any,
                   roll: Any, weights: Any, progress: Any = None) -> Tuple[str, Any, Any, Any, Any]:
    """The Predict event: ``(status Markdown, depth picture, ERP picture, point cloud .glb, downloads)``.

    Never raises: a :class:`~dac_models.web.inputs.WebInputError` becomes the status message with the other
    outputs cleared; anything else is logged with its traceback and reported in one line.
    """
    try:
        img, img_name = upload_path(image, "photo", app)
        if img is None:
            raise WebInputError("no photo: upload one (or paste it) first")
        cam_file, cam_name = upload_path(camera_file, "camera file", app)
        if camera not in camera_choices():
            raise WebInputError(f"unknown camera choice {camera!r}")

        def say(fraction: float, message: str) -> None:
            if progress is not None:
                progress(fraction, desc=message)

        res = app.predict(img, image_name=img_name, camera=camera, camera_file=cam_file, camera_file_name=cam_name,
                          fov_deg=float(fov_deg), pitch_deg=pitch, roll_deg=roll, gravity_auto=bool(auto),
                          weights=weights, progress=say)
    except WebInputError as exc:
        return f"**Error:** {exc}", None, None, None, None
    except Exception as exc:  # noqa: BLE001 - the server keeps serving; the console has the traceback
        _LOG.exception("dac serve: the prediction failed")
        print(f"dac serve: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return (f"**Error:** the prediction failed ({type(exc).__name__}: {exc}); the server's console has the "
                "details"), None, None, None, None
    return res.summary(), res.depth_rgb, res.erp_rgb, res.files["glb"], res.downloads


def _theme() -> Any:
    """Gradio's default look with the system's fonts (the stock theme fetches web fonts from the internet)."""
    import gradio as gr

    return gr.themes.Default(font=["ui-sans-serif", "system-ui", "sans-serif"],
                             font_mono=["ui-monospace", "monospace"])


def build_ui(app: DemoApp) -> Any:
    """The page: inputs on the left, results on the right; returns the ``gr.Blocks`` (not launched).

    Uploads go to the app's :attr:`~dac_models.web.store.TempStore.uploads` (``GRADIO_TEMP_DIR`` is set
    to it, so build one app per process) and Gradio's own cache is swept at the app's age limit too.
    """
    os.environ["GRADIO_ANALYTICS_ENABLED"] = "False"
    from camgeo.io.exif import register_heif

    register_heif()  # Gradio opens an uploaded photo with Pillow before the app sees it: HEIF too, when installed
    os.environ["GRADIO_TEMP_DIR"] = str(app.store.uploads)
    import gradio as gr

    sweep = (int(app.store.sweep_every_s), int(app.store.max_age_s))
    _PROGRESS = gr.Progress(track_tqdm=True)  # Gradio injects it: a released name's download shows in the page
    with gr.Blocks(title="Depth Any Camera", analytics_enabled=False, delete_cache=sweep) as demo:
        gr.Markdown(_INTRO)
        with gr.Row():
            with gr.Column(scale=1):
                image = gr.Image(label="photo (upload or paste)", type="filepath", sources=["upload", "clipboard"],
                                 elem_id="dac-image", height=280)
                camera = gr.Dropdown(camera_choices(), value=EXIF, label="camera", elem_id="dac-camera")
                camera_file = gr.File(label="camera file (any format camgeo reads: camgeo, COLMAP, OpenCV, Kalibr, "
                                            "Basalt, nerfstudio, the DAC sample JSON, ...)",
                                      file_types=CAMERA_FILE_TYPES, type="filepath", elem_id="dac-camera-file",
                                      height=90)
                fov = gr.Slider(20, 170, value=60, step=1, label="pinhole: horizontal field of view (deg)",
                                elem_id="dac-fov")
                auto = gr.Checkbox(label="auto: estimate pitch and roll from the photo's straight lines",
                                   elem_id="dac-auto")
                with gr.Row():
                    pitch = gr.Slider(-90, 90, value=0, step=0.5, label="pitch (deg, up +)", elem_id="dac-pitch")
                    roll = gr.Slider(-90, 90, value=0, step=0.5, label="roll (deg)", elem_id="dac-roll")
                weights = gr.Dropdown(app.choices, value=app.first, label="weights (released names download on first "
                                      "use)", elem_id="dac-weights")
                button = gr.Button("Predict", variant="primary", elem_id="dac-predict")
            with gr.Column(scale=2):
                status = gr.Markdown("Upload a photo, choose its camera and press **Predict**.", elem_id="dac-status")
                with gr.Row():
                    depth = gr.Image(label="range (metres)", interactive=False, format="png", elem_id="dac-depth")
                    erp = gr.Image(label="ERP patch the network saw / its range",
                                   interactive=False, format="png", elem_id="dac-erp")
                cloud = gr.Model3D(label="point cloud (drag to turn, scroll to zoom)", display_mode="point_cloud",
                                   clear_color=(0.08, 0.08, 0.1, 1.0), camera_position=(-90, 80, None),
                                   height=420, elem_id="dac-cloud", interactive=False)
                files = gr.File(label="downloads: range .npy (float32 m, 0 = no depth), 16-bit PNG (mm), PLY, "
                                      "meta.json", file_count="multiple", interactive=False, elem_id="dac-files")
        camera_file.upload(lambda f: CAMERA_FILE, camera_file, camera, preprocess=False)

        def predict(image: Any, camera: Any, camera_file: Any, fov: Any, auto: Any, pitch: Any, roll: Any,
                    weights: Any, progress: Any = _PROGRESS) -> Tuple[str, Any, Any, Any, Any]:
            return handle_predict(app, image, camera, camera_file, fov, auto, pitch, roll, weights, progress)

        button.click(predict, [image, camera, camera_file, fov, auto, pitch, roll, weights],
                     [status, depth, erp, cloud, files], preprocess=False, concurrency_limit=1)
    return demo


def launch_kwargs(app: DemoApp, host: str, port: int) -> Dict[str, Any]:
    """What ``demo.launch`` is given: no share link, no SSR, no API page, uploads capped, our results allowed."""
    return dict(server_name=host, server_port=port, share=False, inbrowser=False, prevent_thread_lock=True,
                show_error=False, quiet=True, ssr_mode=False, max_file_size="200mb", footer_links=[],
                allowed_paths=[str(app.store.results)], theme=_theme())

