"""The local web demo (``dac serve``): drop in a photo and its camera, see metric depth and the point cloud.

Layout: :mod:`.inputs` (the photo, camera files, presets, the estimate from the photo; every problem a
:class:`WebInputError` for the page), :mod:`.app` (:class:`DemoApp`: models loaded once, plans cached,
:class:`DemoResult`), :mod:`.outputs` (pictures, the ``.glb`` point cloud, the downloads), :mod:`.store`
(:class:`TempStore`: uploads and results, swept hourly, removed at exit), :mod:`.ui` (the Gradio page)
and :mod:`.server` (:func:`serve`).  Only :mod:`.ui` and :mod:`.server` need Gradio (the ``web`` extra),
and they import it when called.
"""

from __future__ import annotations

from camgeo._lookup import lazy_exports

_EXPORTS = {
    "DemoApp": "app",
    "DemoResult": "app",
    "WebInputError": "inputs",
    "MAX_PIXELS": "inputs",
    "read_photo": "inputs",
    "camera_choices": "inputs",
    "preset_camera": "inputs",
    "camera_from_file": "inputs",
    "estimate_camera": "inputs",
    "write_glb_points": "outputs",
    "write_downloads": "outputs",
    "TempStore": "store",
    "build_ui": "ui",
    "serve": "server",
    "host_warning": "server",
}

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
