"""The local web demo (``dac serve``): drop in a photo and its camera, see metric depth and the point cloud.

Layout: :mod:`.inputs` (the photo, camera files, presets, the estimate from the photo; every problem a
:class:`WebInputError` for the page), :mod:`.app` (:class:`DemoApp`: models loaded once, plans cached,
:class:`DemoResult`), :mod:`.outputs` (pictures, the ``.glb`` point cloud, the downloads), :mod:`.store`
(:class:`TempStore`: uploads and results, swept hourly, removed at exit), :mod:`.ui` (the Gradio page)
and :mod:`.server` (:func:`serve`).  Only :mod:`.ui` and :mod:`.server` need Gradio (the ``web`` extra),
and they import it when called.
"""

from __future__ import annotations

from camgeo._lookup import exports_by_module, lazy_exports

_EXPORTS = exports_by_module({
    "app": ("DemoApp", "DemoResult"),
    "inputs": ("WebInputError", "MAX_PIXELS", "read_photo", "camera_choices", "preset_camera", "camera_from_file",
               "estimate_camera", "exif_camera"),
    "outputs": ("write_glb_points", "write_downloads"),
    "store": ("TempStore",),
    "ui": ("build_ui",),
    "server": ("serve", "host_warning"),
})

__all__ = list(_EXPORTS)

__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
