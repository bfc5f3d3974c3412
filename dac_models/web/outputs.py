"""What the web demo shows and offers for download: the depth picture with its colour bar, the ERP patch,
the point cloud as a binary glTF (``.glb``), and the files of one prediction.

Downloads of one prediction (``STEM`` is the photo's name without its extension)::

    STEM_range.npy    float32 (H, W), the photo's size: range (distance along each pixel's ray) in metres,
                      NaN where there is no depth (no valid ray, or outside the predicted patch), as the
                      .npy files of ``dac predict``
    STEM_depth.png    16-bit PNG: round(range * 1000), millimetres of range, 0 = no depth
    STEM.ply          coloured points in the camera frame (x right, y down, z forward; metres), every
                      s-th pixel of every s-th row so that at most PLY_POINTS points are written
    STEM_meta.json    how to decode the files, the camera, pitch / roll, the ERP patch, the weights, times

The viewer's ``STEM_cloud.glb`` holds at most :data:`VIEW_POINTS` points, turned into glTF's frame
(y up, z towards the viewer: ``(x, -y, -z)``).
"""

from __future__ import annotations

import json
import math
import re
import struct
from pathlib import Path
from typing import Any, Dict, Optional, Tuple

import numpy as np

__all__ = ["VIEW_POINTS", "PLY_POINTS", "PNG_SCALE", "depth_picture", "erp_picture", "write_glb_points",
           "write_downloads", "stride_for"]

#: Most points in the page's 3-D viewer.
VIEW_POINTS = 80_000
#: Most points in the PLY download.
PLY_POINTS = 1_000_000
#: Units per metre of the 16-bit PNG (millimetres).
PNG_SCALE = 1000.0
#: Tallest picture shown in the page (pixels); larger results are shown reduced (the downloads are full size).
SHOW_HEIGHT = 720
#: Smallest height of the ERP picture (pixels): a small patch is enlarged by whole pixels.
ERP_MIN_HEIGHT = 320


def stride_for(height: int, width: int, most: int) -> int:
    """The smallest pixel stride ``s`` with ``ceil(H / s) * ceil(W / s) <= most``."""
    s = max(1, int(math.sqrt(height * width / most)))
    while math.ceil(height / s) * math.ceil(width / s) > most:
        s += 1
    return s


def _shrink(rgb: np.ndarray, height: int = SHOW_HEIGHT) -> np.ndarray:
    if rgb.shape[0] <= height:
        return rgb
    import cv2

    w = max(1, round(rgb.shape[1] * height / rgb.shape[0]))
    return cv2.resize(rgb, (w, height), interpolation=cv2.INTER_AREA)


def depth_picture(range_m: np.ndarray, valid: np.ndarray) -> Tuple[np.ndarray, Tuple[float, float]]:
    """The colour-mapped range (near red, far blue, no depth black) with a colour bar in metres beside it.

    Returns:
        ``(rgb, (near, far))``: a ``(h, w, 3)`` uint8 picture (reduced to :data:`SHOW_HEIGHT` rows)
        and the metres of the first and last colour (the 2nd and 98th percentiles of the valid range).
    """
    from ..infer.writers import PREVIEW_MIN_HEIGHT, _colour_range, colorize_depth, colour_bar

    d = np.asarray(range_m, np.float64)
    v = np.asarray(valid, bool) & np.isfinite(d)
    lo, hi = _colour_range(d, v, None, None)
    rgb = _shrink(colorize_depth(d, v, lo, hi))
    if rgb.shape[0] < PREVIEW_MIN_HEIGHT:
        rgb = np.concatenate([rgb, np.zeros((PREVIEW_MIN_HEIGHT - rgb.shape[0], rgb.shape[1], 3), np.uint8)])
    bar, _ = colour_bar(rgb.shape[0], lo, hi)
    return np.concatenate([rgb, bar], axis=1), (lo, hi)


def erp_picture(patch_rgb: np.ndarray, erp_range: np.ndarray, erp_valid: np.ndarray,
                colour_range: Tuple[float, float]) -> np.ndarray:
    """The ERP patch the network saw (top) above its predicted range (bottom, the depth picture's colours).

    Args:
        patch_rgb: ``(h, w, 3)`` float in ``[0, 1]`` or uint8: the image warped into the patch.
        erp_range: ``(h, w)`` metric range in the patch.
        erp_valid: ``(h, w)`` bool: patch pixels that show the image.
        colour_range: ``(near, far)`` metres of the colour map.
    """
    from ..infer.writers import colorize_depth

    rgb = np.asarray(patch_rgb)
    if rgb.dtype != np.uint8:
        rgb = (np.clip(rgb, 0.0, 1.0) * 255 + 0.5).astype(np.uint8)
    ok = np.asarray(erp_valid, bool)
    rgb = np.where(ok[..., None], rgb, np.uint8(0))
    rng = colorize_depth(erp_range, ok & (np.asarray(erp_range) > 0), *colour_range)
    k = max(1, -(-ERP_MIN_HEIGHT // (2 * rgb.shape[0])))  # a small patch is shown enlarged (whole pixels)
    rgb, rng = (np.repeat(np.repeat(a, k, axis=0), k, axis=1) for a in (rgb, rng))
    gap = np.full((max(2, rgb.shape[0] // 50), rgb.shape[1], 3), 255, np.uint8)
    return _shrink(np.concatenate([rgb, gap, rng], axis=0))


def _srgb_to_linear(c: np.ndarray) -> np.ndarray:
    x = c.astype(np.float64) / 255.0
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def write_glb_points(path: Any, points: np.ndarray, colors: np.ndarray) -> int:
    """Write coloured points as a binary glTF 2.0 file (one ``POINTS`` primitive, unlit); returns the count.

    Args:
        path: the ``.glb`` file.
        points: ``(N, 3)`` points in the camera frame (x right, y down, z forward), metres; written in
            glTF's frame (y up, z towards the viewer) as ``(x, -y, -z)``.
        colors: ``(N, 3)`` uint8 sRGB colours (stored linear, as glTF's ``COLOR_0`` is).
    """
    pts = np.ascontiguousarray(np.asarray(points, np.float32).reshape(-1, 3) * np.array([1, -1, -1], np.float32))
    n = len(pts)
    lin = _srgb_to_linear(np.asarray(colors, np.uint8).reshape(-1, 3))
    col = np.concatenate([(lin * 255 + 0.5).astype(np.uint8), np.full((n, 1), 255, np.uint8)], axis=1)
    blob = pts.tobytes() + np.ascontiguousarray(col).tobytes()
    lo = pts.min(axis=0).tolist() if n else [0.0] * 3
    hi = pts.max(axis=0).tolist() if n else [0.0] * 3
    doc = {
        "asset": {"version": "2.0", "generator": "dac_models.web"},
        "extensionsUsed": ["KHR_materials_unlit"],
        "scene": 0, "scenes": [{"nodes": [0]}], "nodes": [{"mesh": 0, "name": "points"}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1], "metallicFactor": 0.0},
                       "extensions": {"KHR_materials_unlit": {}}}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "COLOR_0": 1}, "mode": 0, "material": 0}]}],
        "buffers": [{"byteLength": len(blob)}],
        "bufferViews": [{"buffer": 0, "byteOffset": 0, "byteLength": 12 * n, "target": 34962},
                        {"buffer": 0, "byteOffset": 12 * n, "byteLength": 4 * n, "target": 34962}],
        "accessors": [{"bufferView": 0, "componentType": 5126, "count": n, "type": "VEC3", "min": lo, "max": hi},
                      {"bufferView": 1, "componentType": 5121, "normalized": True, "count": n, "type": "VEC4"}],
    }
    js = json.dumps(doc, separators=(",", ":")).encode()
    js += b" " * (-len(js) % 4)
    blob += b"\0" * (-len(blob) % 4)
    chunks = struct.pack("<II", len(js), 0x4E4F534A) + js + struct.pack("<II", len(blob), 0x004E4942) + blob
    Path(path).write_bytes(struct.pack("<III", 0x46546C67, 2, 12 + len(chunks)) + chunks)
    return n


def _stem(name: str) -> str:
    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", Path(name).stem).strip("._") or "photo"
    return stem[:64]


def write_downloads(pred: Any, image: np.ndarray, out_dir: Path, name: str,
                    extra: Optional[Dict[str, Any]] = None) -> Dict[str, str]:
    """Write one prediction's downloads and the viewer's point cloud (see the module notes).

    Args:
        pred: the :class:`~dac_models.infer.DepthPrediction`.
        image: the ``(H, W, 3)`` uint8 photo (the points' colours).
        out_dir: the folder (exists).
        name: the photo's name (its stem names the files).
        extra: more entries for the ``*_meta.json``.

    Returns:
        ``{"range_npy", "depth_png", "ply", "meta", "glb": path}``.
    """
    from camgeo import save_ply

    from ..data.io import write_png16
    from ..infer.writers import _geometry_meta, quantize_depth

    stem = _stem(name)
    files = {k: str(out_dir / f"{stem}{suffix}") for k, suffix in (
        ("range_npy", "_range.npy"), ("depth_png", "_depth.png"), ("ply", ".ply"), ("meta", "_meta.json"),
        ("glb", "_cloud.glb"))}
    rng = np.where(pred.valid, pred.range, np.float32(0)).astype(np.float32)
    np.save(files["range_npy"], np.where(pred.valid, rng, np.float32(np.nan)))
    q, over = quantize_depth(rng, pred.valid, PNG_SCALE)
    write_png16(files["depth_png"], q)
    h, w = rng.shape
    s_ply, s_view = stride_for(h, w, PLY_POINTS), stride_for(h, w, VIEW_POINTS)
    sl = (slice(None, None, s_ply), slice(None, None, s_ply))
    save_ply(files["ply"], pred.points[sl], colors=image[sl], valid=pred.valid[sl])
    sv = (slice(None, None, s_view), slice(None, None, s_view))
    ok = pred.valid[sv]
    n_view = write_glb_points(files["glb"], pred.points[sv][ok], image[sv][ok])
    meta = {
        "range_npy": {"file": Path(files["range_npy"]).name, "dtype": "float32", "shape": [h, w],
                      "units": "metres of range (distance along the pixel's ray)", "invalid": "NaN = no depth"},
        "depth_png": {"file": Path(files["depth_png"]).name, "kind": "range", "units_per_metre": PNG_SCALE,
                      "decode": f"range_m = png / {PNG_SCALE:g}; 0 = no depth", "saturated_pixels": over},
        "ply": {"file": Path(files["ply"]).name, "stride": s_ply, "frame": "camera: x right, y down, z forward; m"},
        "viewer": {"file": Path(files["glb"]).name, "stride": s_view, "points": n_view},
        **_geometry_meta(pred),
        "valid_pixels": int(pred.valid.sum()),
        **(extra or {}),
    }
    Path(files["meta"]).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return files
