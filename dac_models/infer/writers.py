"""Writing predictions: 16-bit depth PNGs, colour-mapped depth, one image's files
(:func:`write_prediction`, what ``dac predict`` writes per image) and whole sequences.

:class:`SequenceWriter` turns the predictions of :func:`~dac_models.infer.video.predict_video`
into a folder::

    OUT/depth/<frame>.png     16-bit depth, round(depth * png_scale), 0 = no depth (mm of range by default)
    OUT/preview.mp4           colour-mapped range, one colour scale for the whole sequence
    OUT/ply/<frame>.ply       coloured point clouds every N frames (ply_every=N; none by default),
                              of every M-th pixel (ply_stride=M)
    OUT/meta.json             how to decode the PNGs, the camera, the patch, the frame list

The PNG / PLY part (:meth:`SequenceWriter.write_files`) and the preview
(:meth:`SequenceWriter.write_preview`, frames in order) are separate so that sharded
processes can each write their own frames' files while one process writes the video.
"""

from __future__ import annotations

import json
import math
import sys
import warnings
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

__all__ = ["colorize_depth", "colour_bar", "preview_image", "quantize_depth", "unique_names", "write_prediction",
           "SequenceWriter"]


def unique_names(names: Sequence[str]) -> List[str]:
    """Output names for ``names`` (file stems, sequence names) that never collide: a repeated name gets
    ``_1``, ``_2``, ... -- skipping suffixes that are names of their own -- in order, so that every
    process of a sharded run derives the same names from the same list.

    Example:
        >>> unique_names(["a", "b", "a", "a_1", "a"])
        ['a', 'b', 'a_2', 'a_1', 'a_3']
    """
    taken = set(names)
    seen: set = set()
    out: List[str] = []
    for name in names:
        if name not in seen:
            seen.add(name)
            out.append(name)
            continue
        k = 1
        while f"{name}_{k}" in taken or f"{name}_{k}" in seen:
            k += 1
        seen.add(f"{name}_{k}")
        out.append(f"{name}_{k}")
    return out


def colorize_depth(depth: np.ndarray, valid: np.ndarray, lo: Optional[float] = None,
                   hi: Optional[float] = None, cmap: str = "turbo_r") -> np.ndarray:
    """Colour-map depth to ``(H, W, 3)`` uint8 (near = red, far = blue; invalid black).

    Args:
        depth: ``(H, W)`` depth.
        valid: ``(H, W)`` bool.
        lo: value of the first colour (default: 2nd percentile of valid depth).
        hi: value of the last colour (default: 98th percentile).
        cmap: a matplotlib colormap name.
    """
    import matplotlib

    d = np.asarray(depth, dtype=np.float64)
    v = np.asarray(valid, dtype=bool) & np.isfinite(d)
    lo, hi = _colour_range(d, v, lo, hi)
    t = np.clip((np.where(v, d, lo) - lo) / (hi - lo), 0, 1)
    rgb = (matplotlib.colormaps[cmap](t)[..., :3] * 255 + 0.5).astype(np.uint8)
    rgb[~v] = 0
    return rgb


def _colour_range(d: np.ndarray, v: np.ndarray, lo: Optional[float], hi: Optional[float]) -> Tuple[float, float]:
    if v.any():
        lo = float(np.percentile(d[v], 2)) if lo is None else lo
        hi = float(np.percentile(d[v], 98)) if hi is None else hi
    lo = 0.0 if lo is None else lo
    hi = lo + 1.0 if hi is None or hi <= lo else hi
    return lo, hi


def _nice_ticks(lo: float, hi: float) -> List[float]:
    """Round values (1, 2 or 5 times a power of ten apart) within ``[lo, hi]``: the coarsest step giving 4 or more."""
    mag = 10.0 ** math.floor(math.log10(hi - lo) + 1e-9)
    ticks: List[float] = []
    for step in (mag, mag / 2, mag / 5, mag / 10, mag / 20):
        first = math.ceil(lo / step - 1e-9)
        ticks = [round(k * step, 10) for k in range(first, math.floor(hi / step + 1e-9) + 1)]
        if len(ticks) >= 4:
            break
    return ticks


#: Smallest height of the preview (pixels): room for the colour bar's labels.
PREVIEW_MIN_HEIGHT = 160


def colour_bar(height: int, lo: float, hi: float, cmap: str = "turbo_r",
               label: str = "range [m]") -> Tuple[np.ndarray, List[Tuple[float, int]]]:
    """A vertical colour bar for :func:`colorize_depth`'s colours, labelled in metres.

    Args:
        height: pixels.
        lo: the value of the bottom colour (metres).
        hi: the value of the top colour (metres).
        cmap: the colormap of the depth panel.
        label: the title above the bar.

    Returns:
        ``(rgb, ticks)``: the ``(height, width, 3)`` uint8 bar (black background, white text)
        and the labelled ``(value, row)`` pairs.
    """
    import cv2

    font = cv2.FONT_HERSHEY_SIMPLEX
    s = float(np.clip(height / 720.0, 0.35, 1.2))
    thick = max(1, int(round(s * 1.5)))
    pad = max(3, int(round(8 * s)))
    ticks = _nice_ticks(lo, hi)
    texts = [f"{t:g}" for t in ticks]
    (tw, th), _ = cv2.getTextSize(label, font, s, thick)
    lw = max([cv2.getTextSize(t, font, s, thick)[0][0] for t in texts] + [0])
    strip = max(8, int(round(height * 0.04)))
    width = max(tw + 2 * pad, pad + strip + pad // 2 + 4 + lw + pad)
    y0, y1 = pad + th + pad, height - pad - 1
    bar = np.zeros((height, width, 3), np.uint8)
    rows = np.arange(y0, y1 + 1)
    values = hi - (rows - y0) / max(1, y1 - y0) * (hi - lo)
    column = colorize_depth(values[:, None], np.ones((rows.size, 1), bool), lo, hi, cmap)
    bar[y0:y1 + 1, pad:pad + strip] = column
    img = np.ascontiguousarray(bar)
    cv2.putText(img, label, (pad, pad + th), font, s, (255, 255, 255), thick, cv2.LINE_AA)
    placed: List[Tuple[float, int]] = []
    for t, text in zip(ticks, texts):
        y = int(round(y0 + (hi - t) / (hi - lo) * (y1 - y0)))
        x = pad + strip
        cv2.line(img, (x, y), (x + 3, y), (255, 255, 255), 1)
        cv2.putText(img, text, (x + pad // 2 + 4, min(height - 1, y + th // 2)), font, s, (255, 255, 255), thick,
                    cv2.LINE_AA)
        placed.append((t, y))
    return img, placed


def preview_image(image: np.ndarray, depth: np.ndarray, valid: np.ndarray, lo: Optional[float] = None,
                  hi: Optional[float] = None) -> Tuple[np.ndarray, Tuple[float, float]]:
    """``input | colour-mapped range | colour bar in metres`` as one RGB image, and the colour range.

    Images shorter than :data:`PREVIEW_MIN_HEIGHT` are padded with black rows below, so the
    bar's labels stay legible; the first two panels' top-left ``(H, W)`` are the input and its
    colours exactly.
    """
    d = np.asarray(depth, np.float64)
    v = np.asarray(valid, bool) & np.isfinite(d)
    lo, hi = _colour_range(d, v, lo, hi)
    h, w = d.shape
    rgb = np.concatenate([np.asarray(image, np.uint8), colorize_depth(d, v, lo, hi)], axis=1)
    if h < PREVIEW_MIN_HEIGHT:
        rgb = np.concatenate([rgb, np.zeros((PREVIEW_MIN_HEIGHT - h, 2 * w, 3), np.uint8)], axis=0)
    bar, _ = colour_bar(rgb.shape[0], lo, hi)
    return np.concatenate([rgb, bar], axis=1), (lo, hi)


def _check_stride(value: Any, name: str = "ply_stride") -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a positive integer (1: every pixel), got {value!r}")
    return int(value)


def _save_ply(path: str, pred: Any, colors: Optional[np.ndarray], stride: int) -> None:
    """The prediction's valid points (every ``stride``-th pixel of every ``stride``-th row) as a PLY."""
    from camgeo import save_ply

    sl = (slice(None, None, stride), slice(None, None, stride))
    save_ply(path, pred.points[sl], colors=None if colors is None else colors[sl], valid=pred.valid[sl])


def quantize_depth(depth: np.ndarray, valid: np.ndarray, scale: float) -> Tuple[np.ndarray, int]:
    """``round(depth * scale)`` as uint16 with 0 = no depth: ``(values, pixels saturated at 65535)``.

    A valid pixel never reads as 0 (it becomes 1).
    """
    q = np.rint(np.where(valid, depth, 0.0) * scale)
    over = int(np.count_nonzero(valid & (q > 65535)))
    q = np.clip(q, 0, 65535).astype(np.uint16)
    q[valid & (q == 0)] = 1
    return q, over


def _geometry_meta(pred: Any) -> Dict[str, Any]:
    """The camera, pitch / roll (degrees), ERP patch and metric factor of a prediction, for a sidecar JSON."""
    return {"camera": pred.camera.to_dict(), "pitch_deg": math.degrees(pred.pitch),
            "roll_deg": math.degrees(pred.roll),
            **({"gravity": pred.gravity.to_dict()} if getattr(pred, "gravity", None) is not None else {}),
            "erp_patch": pred.patch.to_dict(),
            "scale_factor": pred.scale_factor}


class SequenceWriter:
    """Write a sequence of predictions of one camera into a folder (see the module notes).

    Args:
        out_dir: the folder (created).
        png: write ``depth/<frame>.png``.
        png_scale: PNG units per metre (1000: millimetres).
        png_kind: ``"range"`` or ``"z"`` in the PNGs.
        preview: write a colour preview video.
        preview_range: ``(near, far)`` metres of the colour scale (default: the 2nd / 98th
            percentiles of the first previewed frame, kept for the whole sequence).
        fps: frame rate of the preview (default 10).
        ply_every: write a PLY for frames whose index is a multiple of this (0: none).
        ply_stride: the PLYs hold every ``ply_stride``-th pixel of every ``ply_stride``-th row
            (1: all; 4: a sixteenth).
        codec: FourCC of the preview (default ``"mp4v"`` in ``preview.mp4``; when this OpenCV
            build cannot encode it, ``"MJPG"`` in ``preview.avi`` with a warning).
        meta: extra entries for ``meta.json``.
    """

    def __init__(self, out_dir: Union[str, Path], *, png: bool = True, png_scale: float = 1000.0,
                 png_kind: str = "range", preview: bool = True, preview_range: Optional[Tuple[float, float]] = None,
                 fps: Optional[float] = None, ply_every: int = 0, ply_stride: int = 1, codec: str = "mp4v",
                 meta: Optional[Dict[str, Any]] = None) -> None:
        if png_kind not in ("range", "z"):
            raise ValueError(f"png_kind must be 'range' or 'z', got {png_kind!r}")
        if not (isinstance(png_scale, (int, float)) and math.isfinite(png_scale) and png_scale > 0):
            raise ValueError(f"png_scale must be a positive number, got {png_scale!r}")
        if isinstance(ply_every, bool) or not isinstance(ply_every, int) or ply_every < 0:
            raise ValueError(f"ply_every must be a non-negative integer, got {ply_every!r}")
        if preview_range is not None:
            lo, hi = (float(v) for v in preview_range)
            if not (math.isfinite(lo) and math.isfinite(hi) and hi > lo):
                raise ValueError(f"preview_range must be (near, far) with far > near, got {preview_range!r}")
            preview_range = (lo, hi)
        if fps is not None and not (math.isfinite(float(fps)) and float(fps) > 0):
            raise ValueError(f"fps must be positive, got {fps!r}")
        self.out_dir = Path(out_dir)
        self.png, self.png_scale, self.png_kind = bool(png), float(png_scale), png_kind
        self.preview, self.preview_range = bool(preview), preview_range
        self.fps = float(fps) if fps is not None else 10.0
        self.ply_every, self.ply_stride, self.codec = ply_every, _check_stride(ply_stride), codec
        self.meta: Dict[str, Any] = dict(meta or {})
        self.frames: List[str] = []
        self.saturated = 0
        self.preview_path: Optional[Path] = None
        self.preview_frames = 0
        self._video: Any = None
        self._geometry: Optional[Dict[str, Any]] = None  # of the first prediction, for meta.json
        self.gravity: List[Tuple[int, Dict[str, Any]]] = []  # (frame index, GravityInfo.to_dict()) when estimated
        self.out_dir.mkdir(parents=True, exist_ok=True)

    # ---------------------------------------------------------------- files
    def write_files(self, pred: Any) -> Dict[str, str]:
        """The depth PNG (and the PLY when due) of one prediction; returns ``{kind: path}``."""
        from ..data.io import write_png16

        frame = pred.frame
        name = frame.name if frame is not None else f"frame_{len(self.frames):06d}"
        index = frame.index if frame is not None else len(self.frames)
        files: Dict[str, str] = {}
        if self._geometry is None:
            self._geometry = _geometry_meta(pred)
        g = getattr(pred, "gravity", None)
        if g is not None and g.source != "given":
            self.gravity.append((index, {"name": name, **g.to_dict()}))
        if self.png:
            depth, ok = (pred.range, pred.valid) if self.png_kind == "range" else (pred.z, pred.z_valid)
            q, over = quantize_depth(depth, ok, self.png_scale)
            self.saturated += over
            files["depth_png"] = str(self.out_dir / "depth" / f"{name}.png")
            write_png16(files["depth_png"], q)
        if self.ply_every and index % self.ply_every == 0:
            image = frame.image if frame is not None else None
            colors = image if isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3 else None
            files["ply"] = str(self.out_dir / "ply" / f"{name}.ply")
            Path(files["ply"]).parent.mkdir(parents=True, exist_ok=True)
            _save_ply(files["ply"], pred, colors, self.ply_stride)
        self.frames.append(name)
        return files

    # -------------------------------------------------------------- preview
    def write_preview(self, depth: np.ndarray, valid: np.ndarray) -> None:
        """Append one frame (metric range and validity) to the preview video; frames in order."""
        if not self.preview:
            return
        if self.preview_range is None:
            self.preview_range = _colour_range(np.asarray(depth, np.float64), np.asarray(valid, bool), None, None)
        lo, hi = self.preview_range
        rgb = colorize_depth(depth, valid, lo, hi)
        if self._video is None:
            self._video = self._open_video(rgb.shape[1], rgb.shape[0])
        self._video.write(np.ascontiguousarray(rgb[..., ::-1]))
        self.preview_frames += 1

    def _open_video(self, width: int, height: int) -> Any:
        import cv2

        for codec, ext in ((self.codec, ".mp4" if self.codec == "mp4v" else ".avi"), ("MJPG", ".avi")):
            path = self.out_dir / f"preview{ext}"
            vw = cv2.VideoWriter(str(path), cv2.VideoWriter.fourcc(*codec), self.fps, (width, height))
            if vw.isOpened():
                if codec != self.codec:
                    warnings.warn(f"this OpenCV build cannot encode {self.codec!r}; the preview is {path.name} "
                                  f"({codec})", RuntimeWarning, stacklevel=3)
                self.preview_path = path
                return vw
            vw.release()
            path.unlink(missing_ok=True)
        raise ValueError(f"cannot write a preview video into {str(self.out_dir)!r}: OpenCV encodes neither "
                         f"{self.codec!r} nor 'MJPG' here (use --no-preview)")

    def write(self, pred: Any) -> Dict[str, str]:
        """:meth:`write_files` and :meth:`write_preview` of one prediction."""
        files = self.write_files(pred)
        self.write_preview(pred.range, pred.valid)
        return files

    # ---------------------------------------------------------------- close
    def close(self, frames: Optional[List[str]] = None, saturated: Optional[int] = None,
              gravity: Optional[List[Tuple[int, Dict[str, Any]]]] = None) -> Dict[str, Any]:
        """Finish the preview and write ``meta.json``; returns its content.

        Args:
            frames: every frame name written (sharded runs: all processes'; default: this writer's).
            saturated: pixels saturated in the PNGs (default: this writer's count).
            gravity: ``(frame index, entry)`` of every frame whose pitch / roll were estimated
                (sharded runs: all processes'; default: this writer's); written as ``gravity.frames``
                in frame order.
        """
        if self._video is not None:
            self._video.release()
            self._video = None
        frames = list(self.frames if frames is None else frames)
        meta: Dict[str, Any] = {
            "frames": len(frames),
            "names": frames,
            "depth_png": None if not self.png else {
                "folder": "depth", "kind": self.png_kind, "units_per_metre": self.png_scale,
                "decode": f"depth_m = png / {self.png_scale:g}; 0 = no depth",
                "saturated_pixels": int(self.saturated if saturated is None else saturated)},
            "preview": None if self.preview_path is None else {
                "file": self.preview_path.name, "fps": self.fps, "frames": self.preview_frames,
                "colour_range_m": list(self.preview_range or ()), "colormap": "turbo_r (near red, far blue)"},
            "ply_every": self.ply_every,
            "ply_stride": self.ply_stride,
        }
        meta.update(self._geometry or {})
        grav = sorted(self.gravity if gravity is None else gravity, key=lambda g: g[0])
        if grav:
            meta["gravity"] = {"mode": "auto", "frames": [g for _, g in grav],
                               "level_fallbacks": sum(g["source"] == "level" for _, g in grav)}
        meta.update(self.meta)
        (self.out_dir / "meta.json").write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
        return meta


def write_prediction(pred: Any, image: np.ndarray, out_dir: Path, stem: str, png_scale: float = 1000.0,
                     png_kind: str = "range", ply: bool = True, preview: bool = True, ply_stride: int = 1,
                     extra: Optional[Dict[str, Any]] = None) -> Dict[str, str]:
    """Write the files of one prediction into ``out_dir``.

    Files: ``<stem>_depth.png`` (16-bit, ``round(depth * png_scale)``, 0 = no depth; by default
    millimetres of range), ``<stem>_range.npy`` and ``<stem>_z.npy`` (float32 metres, NaN
    where undefined), ``<stem>_preview.png`` (input | colour-mapped range | colour bar in
    metres: :func:`preview_image`), ``<stem>.ply`` (coloured points in the camera frame,
    metres; every ``ply_stride``-th pixel of every ``ply_stride``-th row) and ``<stem>_meta.json``.

    Returns:
        ``{kind: path}`` of the files written.
    """
    from ..data.io import write_png16, write_rgb

    ply_stride = _check_stride(ply_stride)
    out_dir.mkdir(parents=True, exist_ok=True)
    files: Dict[str, str] = {}
    depth = pred.range if png_kind == "range" else pred.z
    dvalid = pred.valid if png_kind == "range" else pred.z_valid
    q, over = quantize_depth(depth, dvalid, png_scale)
    if over:
        print(f"dac predict: warning: {stem}: {over} pixels exceed {65535 / png_scale:g} m and are saturated "
              f"in the 16-bit PNG (the .npy files hold the exact values; use --png-scale)", file=sys.stderr)
    files["depth_png"] = str(out_dir / f"{stem}_depth.png")
    write_png16(files["depth_png"], q)
    for kind, arr, ok in (("range", pred.range, pred.valid), ("z", pred.z, pred.z_valid)):
        files[f"{kind}_npy"] = str(out_dir / f"{stem}_{kind}.npy")
        np.save(files[f"{kind}_npy"], np.where(ok, arr, np.nan).astype(np.float32))
    colour_range = None
    if preview:
        files["preview"] = str(out_dir / f"{stem}_preview.png")
        rgb, colour_range = preview_image(image, pred.range, pred.valid)
        write_rgb(files["preview"], rgb)
    if ply:
        files["ply"] = str(out_dir / f"{stem}.ply")
        _save_ply(files["ply"], pred, image, ply_stride)
    meta = {
        "depth_png": {"file": Path(files["depth_png"]).name, "kind": png_kind, "units_per_metre": png_scale,
                      "decode": f"depth_m = png / {png_scale:g}; 0 = no depth"},
        "npy": {"range": Path(files["range_npy"]).name, "z": Path(files["z_npy"]).name,
                "units": "metres, NaN = no depth"},
        **_geometry_meta(pred),
        "valid_pixels": int(pred.valid.sum()),
    }
    if colour_range is not None:
        meta["preview"] = {"file": Path(files["preview"]).name, "layout": "input | range | colour bar",
                           "colour_range_m": list(colour_range), "colormap": "turbo_r (near red, far blue)"}
    if ply:
        meta["ply"] = {"file": Path(files["ply"]).name, "stride": ply_stride}
    meta.update(extra or {})
    files["meta"] = str(out_dir / f"{stem}_meta.json")
    Path(files["meta"]).write_text(json.dumps(meta, indent=2) + "\n", encoding="utf-8")
    return files
