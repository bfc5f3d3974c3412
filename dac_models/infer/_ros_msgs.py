"""ROS messages <-> arrays and cameras: images in, depth / point clouds / camera_info out.

The functions read messages by attribute, so they take what ``rosbags`` deserialises from
ROS 1 bags (``D``, ``K`` ... upper case; a ``seq`` in the header) and ROS 2 bags / MCAP
files (``d``, ``k`` ...) alike; the messages they build are ROS 2 (``sensor_msgs/msg/...``
of the typestore passed).  ROS uses OpenCV's pixel convention (the centre of the top-left
pixel at (0, 0)), camgeo's own: intrinsics pass unchanged.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Dict, Optional, Tuple

import numpy as np

if TYPE_CHECKING:
    from camgeo.cameras.base import CameraModel

IMAGE = "sensor_msgs/msg/Image"
COMPRESSED = "sensor_msgs/msg/CompressedImage"
CAMERA_INFO = "sensor_msgs/msg/CameraInfo"
POINTS = "sensor_msgs/msg/PointCloud2"
IMAGE_TYPES = (IMAGE, COMPRESSED)

#: raw encodings read: name -> (channels, bytes per channel, how they become RGB)
ENCODINGS: Dict[str, Tuple[int, int, str]] = {
    "rgb8": (3, 1, "rgb"), "bgr8": (3, 1, "bgr"), "8UC3": (3, 1, "bgr"),
    "rgba8": (4, 1, "rgb"), "bgra8": (4, 1, "bgr"), "8UC4": (4, 1, "bgr"),
    "mono8": (1, 1, "mono"), "8UC1": (1, 1, "mono"),
    "mono16": (1, 2, "mono16"), "16UC1": (1, 2, "mono16"),
    "rgb16": (3, 2, "rgb"), "bgr16": (3, 2, "bgr"), "16UC3": (3, 2, "bgr"),
    "rgba16": (4, 2, "rgb"), "bgra16": (4, 2, "bgr"),
    # colour-filter mosaics, demosaiced by OpenCV (its Bayer names count from the second row and column)
    "bayer_rggb8": (1, 1, "bayer_BG"), "bayer_bggr8": (1, 1, "bayer_RG"),
    "bayer_gbrg8": (1, 1, "bayer_GR"), "bayer_grbg8": (1, 1, "bayer_GB"),
    "bayer_rggb16": (1, 2, "bayer_BG"), "bayer_bggr16": (1, 2, "bayer_RG"),
    "bayer_gbrg16": (1, 2, "bayer_GR"), "bayer_grbg16": (1, 2, "bayer_GB"),
    # 4:2:2 YUV, two bytes a pixel (ROS's "yuv422" is UYVY), and 4:2:0 NV21 (a w x 3h/2 plane)
    "yuv422": (2, 1, "yuv_UYVY"), "uyvy": (2, 1, "yuv_UYVY"), "yuv422_yuy2": (2, 1, "yuv_YUY2"),
    "yuyv": (2, 1, "yuv_YUY2"), "nv21": (1, 1, "yuv_NV21"),
}

#: other spellings of the CameraInfo distortion models seen in the wild
_ALIASES = {"fisheye": "equidistant", "kannala_brandt": "equidistant", "": "plumb_bob", "none": "plumb_bob"}


class RecordingError(ValueError):
    """A recording that cannot be read as asked (missing topic, no camera, corrupt or truncated file).

    Defined here, the bottom of the recordings' modules, so that every one of them can raise it;
    :mod:`dac_models.infer.recording` exports it."""


class MessageError(ValueError):
    """A message that cannot be read (an unsupported encoding, a short buffer, an uncalibrated camera)."""


def stamp_ns(header: Any) -> int:
    """A header's stamp in nanoseconds."""
    st = header.stamp
    return int(st.sec) * 1_000_000_000 + int(st.nanosec)


def _field(msg: Any, name: str) -> Any:
    """``msg.name`` (ROS 2 spelling) or ``msg.NAME`` (ROS 1)."""
    value = getattr(msg, name, None)
    return getattr(msg, name.upper()) if value is None else value


def decode_image(msg: Any, msgtype: str) -> np.ndarray:
    """RGB ``(H, W, 3)`` uint8 of a ``sensor_msgs/Image`` or ``sensor_msgs/CompressedImage``.

    Raw encodings: :data:`ENCODINGS` (16-bit channels are shifted to 8 bits; alpha dropped; Bayer
    mosaics demosaiced and YUV converted by OpenCV, BT.601 as ``cv_bridge`` does).
    Compressed: whatever OpenCV decodes (jpeg, png, ...); ``compressedDepth`` is refused.

    Raises:
        MessageError: an unsupported encoding or format, or a buffer shorter than the size says.
    """
    if msgtype == COMPRESSED:
        return _decode_compressed(msg)
    enc = str(msg.encoding)
    if enc not in ENCODINGS:
        raise MessageError(f"image encoding {enc!r} is not supported (supported: {', '.join(ENCODINGS)}, and "
                           "sensor_msgs/CompressedImage jpeg/png)")
    ch, nb, kind = ENCODINGS[enc]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if kind.startswith(("yuv", "bayer")) and (w % 2 or h % 2):
        raise MessageError(f"image {w}x{h} {enc}: a {kind.split('_')[0]} image needs an even width and height")
    rows_in = h * 3 // 2 if kind == "yuv_NV21" else h  # NV21: the luma rows, then the interleaved V/U rows
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    row = w * ch * nb
    if h <= 0 or w <= 0 or step < row or data.size < (rows_in - 1) * step + row:
        raise MessageError(f"image {w}x{h} {enc} with step {step} needs {(rows_in - 1) * step + row} bytes, "
                           f"got {data.size}")
    if data.size < rows_in * step:  # a last row without its padding
        data = np.concatenate([data, np.zeros(rows_in * step - data.size, np.uint8)])
    rows = data[:rows_in * step].reshape(rows_in, step)[:, :row]
    px = rows.copy().view(">u2" if int(msg.is_bigendian) else "<u2") if nb == 2 else rows
    px = px.reshape(rows_in, w, ch)
    if kind.startswith(("bayer", "yuv")):
        return _convert_cv2(px if ch == 2 else px[..., 0], kind)
    if nb == 2:
        px = (px >> 8).astype(np.uint8)
    if kind.startswith("mono"):
        return np.repeat(px, 3, axis=2)
    rgb = px[..., :3] if kind == "rgb" else px[..., 2::-1]
    return np.ascontiguousarray(rgb)


def _convert_cv2(px: np.ndarray, kind: str) -> np.ndarray:
    """RGB uint8 of a Bayer mosaic (8 or 16 bits) or a YUV image, by ``cv2.cvtColor``."""
    import cv2

    family, name = kind.split("_")
    code = getattr(cv2, f"COLOR_Bayer{name}2RGB" if family == "bayer" else f"COLOR_YUV2RGB_{name}")
    rgb = cv2.cvtColor(np.ascontiguousarray(px), code)
    if rgb.dtype == np.uint16:  # 16-bit mosaics: the top byte
        rgb = (np.asarray(rgb, dtype=np.uint16) >> 8).astype(np.uint8)
    return np.ascontiguousarray(rgb)


def _decode_compressed(msg: Any) -> np.ndarray:
    import cv2

    fmt = str(msg.format)
    if "compresseddepth" in fmt.lower():
        raise MessageError(f"compressed format {fmt!r} is a depth image, not a camera image")
    buf = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR) if buf.size else None
    if bgr is None:
        raise MessageError(f"compressed image ({fmt or 'no format'}, {buf.size} bytes) cannot be decoded")
    return np.ascontiguousarray(bgr[..., ::-1])


def info_key(msg: Any) -> Tuple[Any, ...]:
    """What identifies a CameraInfo's camera: size, distortion model, D, K, R and P (not the header)."""
    arrays = tuple(tuple(float(v) for v in np.asarray(_field(msg, n), float).reshape(-1)) for n in "dkrp")
    return (int(msg.width), int(msg.height), str(msg.distortion_model)) + arrays


def camera_from_info(msg: Any) -> CameraModel:
    """The camgeo camera of a ``sensor_msgs/CameraInfo``: ``plumb_bob`` / ``rational_polynomial`` ->
    ``opencv`` (``pinhole`` when every coefficient is 0), ``equidistant`` -> ``kannala_brandt``.

    The camera is the raw (distorted) image's, ``K`` + ``D``, as camgeo's ROS camera_info file
    reader takes it; ``R`` / ``P`` (rectification) are not used.

    Raises:
        MessageError: ``K`` is zero (an uncalibrated camera), has skew, the size is 0, the
            distortion model is not one of the above, or binning / ROI is set.
    """
    import camgeo

    K = [float(v) for v in np.asarray(_field(msg, "k"), dtype=np.float64).reshape(-1)]
    w, h = int(msg.width), int(msg.height)
    if len(K) != 9 or not any(K):
        raise MessageError("CameraInfo has no calibration (K is zero): pass a camera file (--camera)")
    if w <= 0 or h <= 0:
        raise MessageError(f"CameraInfo has no image size ({w}x{h})")
    if abs(K[1]) > 1e-9 * abs(K[0]):
        raise MessageError(f"CameraInfo K has skew {K[1]:g}; camgeo's ROS models have none")
    bx, by = int(getattr(msg, "binning_x", 0) or 0), int(getattr(msg, "binning_y", 0) or 0)
    roi = getattr(msg, "roi", None)
    if bx > 1 or by > 1 or (roi is not None and (int(roi.width) or int(roi.height))):
        raise MessageError("CameraInfo with binning or a region of interest is not supported: pass --camera")
    from camgeo.io._ros import ROS_MODELS, ros_model  # the camera_info file reader's one mapping

    name = str(msg.distortion_model)
    dm = _ALIASES.get(name.lower(), name)
    if dm not in ROS_MODELS:
        raise MessageError(f"CameraInfo distortion_model {name!r} is not supported (supported: "
                           f"{', '.join(ROS_MODELS)})")
    n = max(ROS_MODELS[dm])
    D = [float(v) for v in np.asarray(_field(msg, "d"), dtype=np.float64).reshape(-1)]
    if len(D) > n and any(D[n:]):
        raise MessageError(f"CameraInfo {dm} has {len(D)} coefficients, {n} expected: {D}")
    model, dist = ros_model(dm, D[:n])
    params: Dict[str, float] = {"fx": K[0], "fy": K[4], "cx": K[2], "cy": K[5], **dist}
    try:
        return camgeo.camera_from_dict({"model": model, "width": w, "height": h, "params": params})
    except (TypeError, ValueError) as exc:
        raise MessageError(f"CameraInfo ({dm}): {exc}") from None


def info_fields(camera: CameraModel) -> Optional[Tuple[str, list]]:
    """``(distortion_model, D)`` of a camera that ROS can express (pinhole, opencv without prism /
    tilt terms, kannala_brandt), else ``None``."""
    from camgeo.io._ros import ros_distortion  # the ROS camera_info file writer's one mapping

    try:
        return ros_distortion(camera)
    except ValueError:
        return None


def header(typestore: Any, stamp: int, frame_id: str) -> Any:
    """A ROS 2 ``std_msgs/Header``."""
    T = typestore.types
    sec, nsec = divmod(int(stamp), 1_000_000_000)
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame_id)


def info_message(typestore: Any, camera: CameraModel, hdr: Any) -> Optional[Any]:
    """A ``sensor_msgs/CameraInfo`` of ``camera`` (``None`` when ROS cannot express the model)."""
    fields = info_fields(camera)
    if fields is None:
        return None
    dm, d = fields
    p = camera.params
    fx, fy, cx, cy = (float(p[k]) for k in ("fx", "fy", "cx", "cy"))
    T = typestore.types
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return T[CAMERA_INFO](
        header=hdr, height=int(camera.height), width=int(camera.width), distortion_model=dm,
        d=np.asarray(d, np.float64), k=np.array([fx, 0, cx, 0, fy, cy, 0, 0, 1], np.float64),
        r=np.eye(3).reshape(-1), p=np.array([fx, 0, cx, 0, 0, fy, cy, 0, 0, 0, 1, 0], np.float64),
        binning_x=0, binning_y=0, roi=roi)


def restamped_info(typestore: Any, msg: Any, hdr: Any) -> Any:
    """A copy of a (ROS 1 or ROS 2) ``CameraInfo`` as a ROS 2 message with the header ``hdr``."""
    T = typestore.types
    roi = getattr(msg, "roi", None)
    roi_msg = T["sensor_msgs/msg/RegionOfInterest"](
        x_offset=int(roi.x_offset), y_offset=int(roi.y_offset), height=int(roi.height), width=int(roi.width),
        do_rectify=bool(roi.do_rectify)) if roi is not None else \
        T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    return T[CAMERA_INFO](
        header=hdr, height=int(msg.height), width=int(msg.width), distortion_model=str(msg.distortion_model),
        d=np.asarray(_field(msg, "d"), np.float64).reshape(-1), k=np.asarray(_field(msg, "k"), np.float64).reshape(-1),
        r=np.asarray(_field(msg, "r"), np.float64).reshape(-1), p=np.asarray(_field(msg, "p"), np.float64).reshape(-1),
        binning_x=int(getattr(msg, "binning_x", 0) or 0), binning_y=int(getattr(msg, "binning_y", 0) or 0),
        roi=roi_msg)


def depth_message(typestore: Any, rng: np.ndarray, valid: np.ndarray, hdr: Any) -> Any:
    """A ``sensor_msgs/Image`` ``32FC1`` of range (metres along the ray; 0 where not ``valid``)."""
    d = np.where(valid, rng, 0).astype("<f4")
    h, w = d.shape
    return typestore.types[IMAGE](header=hdr, height=h, width=w, encoding="32FC1", is_bigendian=0, step=4 * w,
                                  data=np.frombuffer(d.tobytes(), np.uint8))


def depth_from_message(msg: Any) -> np.ndarray:
    """The ``(H, W)`` float32 array of a ``32FC1`` image (for readers and tests)."""
    if str(msg.encoding) != "32FC1":
        raise MessageError(f"expected a 32FC1 image, got {msg.encoding!r}")
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    rows = np.asarray(msg.data, np.uint8)[:h * step].reshape(h, step)[:, :4 * w]
    return rows.copy().view(">f4" if int(msg.is_bigendian) else "<f4").reshape(h, w).astype(np.float32)


def points_message(typestore: Any, points: np.ndarray, valid: np.ndarray, rgb: Optional[np.ndarray], hdr: Any,
                   stride: int = 1) -> Any:
    """A ``sensor_msgs/PointCloud2`` of the valid pixels (every ``stride``-th of every ``stride``-th row):
    ``x, y, z`` float32 metres in the camera frame (x right, y down, z forward) and, with ``rgb``,
    a packed ``rgb`` float32 field (``0x00RRGGBB`` bits, as PCL and RViz read it)."""
    T = typestore.types
    pts = points[::stride, ::stride].reshape(-1, 3)
    ok = valid[::stride, ::stride].reshape(-1)
    cols = 4 if rgb is not None else 3
    rec = np.zeros((int(ok.sum()), cols), "<f4")
    rec[:, :3] = pts[ok]
    if rgb is not None:
        c = rgb[::stride, ::stride].reshape(-1, 3)[ok].astype(np.uint32)
        rec[:, 3] = ((c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]).astype("<u4").view("<f4")
    names = ("x", "y", "z", "rgb")[:cols]
    fields = [T["sensor_msgs/msg/PointField"](name=n, offset=4 * i, datatype=7, count=1) for i, n in enumerate(names)]
    return T[POINTS](header=hdr, height=1, width=rec.shape[0], fields=fields, is_bigendian=False,
                     point_step=4 * cols, row_step=4 * cols * rec.shape[0],
                     data=np.frombuffer(rec.tobytes(), np.uint8), is_dense=True)


def points_from_message(msg: Any) -> np.ndarray:
    """``(N, F)`` float32 of a PointCloud2 whose fields are all float32 (x, y, z [, rgb]), for tests and readers."""
    n = len(msg.fields)
    return np.asarray(msg.data, np.uint8).copy().view("<f4").reshape(-1, n)
