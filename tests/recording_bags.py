"""Recordings written with rosbags for the recording tests and benchmark: ROS 1 bags, ROS 2 bags
(sqlite3 / MCAP storage) with images of any encoding, a CameraInfo topic and known stamps."""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Optional, Sequence

import numpy as np

W, H = 64, 48
T0 = 1_700_000_000_000_000_000  # log time of the first message, ns
STEP = 100_000_000  # 10 Hz
STAMP_OFFSET = 12_345  # header stamps differ from log times


def frame_rgb(i: int, w: int = W, h: int = H) -> np.ndarray:
    """A smooth, frame-dependent RGB image (survives jpeg)."""
    y, x = np.mgrid[0:h, 0:w]
    r = (x * 255 // max(w - 1, 1) + 7 * i) % 256
    g = (y * 255 // max(h - 1, 1)) % 256
    b = np.full_like(x, (40 + 20 * i) % 256)
    return np.stack([r, g, b], -1).astype(np.uint8)


def bayer_mosaic(rgb: np.ndarray, pattern: str) -> np.ndarray:
    """The one-channel colour-filter mosaic of ``rgb`` for a 2x2 ``pattern`` such as ``"RGGB"``."""
    out = np.zeros(rgb.shape[:2], rgb.dtype)
    for k, c in enumerate(pattern):
        dy, dx = divmod(k, 2)
        out[dy::2, dx::2] = rgb[dy::2, dx::2, "RGB".index(c)]
    return out


def yuv_of(rgb: np.ndarray) -> np.ndarray:
    """BT.601 studio-swing Y, U, V of ``rgb`` (float)."""
    r, g, b = (rgb[..., i].astype(float) for i in range(3))
    y = 16 + 0.257 * r + 0.504 * g + 0.098 * b
    return np.stack([y, 128 - 0.148 * r - 0.291 * g + 0.439 * b, 128 + 0.439 * r - 0.368 * g - 0.071 * b], -1)


def uyvy_of(rgb: np.ndarray) -> np.ndarray:
    """ROS ``yuv422`` (UYVY) bytes ``(H, W, 2)`` of ``rgb``: chroma averaged over each pixel pair."""
    yuv = yuv_of(rgb)
    out = np.zeros(rgb.shape[:2] + (2,))
    out[..., 1] = yuv[..., 0]
    out[:, 0::2, 0] = (yuv[:, 0::2, 1] + yuv[:, 1::2, 1]) / 2
    out[:, 1::2, 0] = (yuv[:, 0::2, 2] + yuv[:, 1::2, 2]) / 2
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def image_msg(ts, hdr, rgb: np.ndarray, encoding: str):
    import cv2

    T = ts.types
    if encoding in ("jpeg", "png"):
        ok, buf = cv2.imencode(f".{'jpg' if encoding == 'jpeg' else 'png'}", rgb[..., ::-1])
        assert ok
        return T["sensor_msgs/msg/CompressedImage"](header=hdr, format=encoding, data=buf.reshape(-1))
    if encoding.startswith("bayer_"):
        px = bayer_mosaic(rgb, encoding[6:10].upper())
    elif encoding == "yuv422":
        px = uyvy_of(rgb)
    else:
        px = {"rgb8": rgb, "bgr8": rgb[..., ::-1], "mono8": rgb[..., 1],
              "rgba8": np.dstack([rgb, np.full(rgb.shape[:2], 9)]), "mono16": rgb[..., 1].astype(np.uint16) * 257,
              "rgb16": rgb.astype(np.uint16) * 257}[encoding]
    px = np.ascontiguousarray(px)
    h, w = rgb.shape[:2]
    data = px.astype("<u2").view(np.uint8).reshape(-1) if px.dtype == np.uint16 else px.astype(np.uint8).reshape(-1)
    return T["sensor_msgs/msg/Image"](header=hdr, height=h, width=w, encoding=encoding, is_bigendian=0,
                                      step=data.size // h, data=data)


def header(ts, stamp: int, frame_id: str, ros1: bool):
    T = ts.types
    t = T["builtin_interfaces/msg/Time"](sec=stamp // 10**9, nanosec=stamp % 10**9)
    return T["std_msgs/msg/Header"](seq=0, stamp=t, frame_id=frame_id) if ros1 else \
        T["std_msgs/msg/Header"](stamp=t, frame_id=frame_id)


def info_msg(ts, hdr, ros1: bool, model: str = "plumb_bob", d: Sequence[float] = (0.01, -0.002, 0, 0, 0),
             w: int = W, h: int = H):
    T = ts.types
    f, cx, cy = 0.9 * w, (w - 1) / 2, (h - 1) / 2
    k = np.array([f, 0, cx, 0, f, cy, 0, 0, 1], float)
    p = np.array([f, 0, cx, 0, 0, f, cy, 0, 0, 0, 1, 0], float)
    roi = T["sensor_msgs/msg/RegionOfInterest"](x_offset=0, y_offset=0, height=0, width=0, do_rectify=False)
    keys = ("D", "K", "R", "P") if ros1 else ("d", "k", "r", "p")
    kw = dict(zip(keys, (np.asarray(d, float), k, np.eye(3).reshape(-1), p)))
    return T["sensor_msgs/msg/CameraInfo"](header=hdr, height=h, width=w, distortion_model=model, binning_x=0,
                                           binning_y=0, roi=roi, **kw)


def write_bag(path: Path, *, kind: str = "ros2", encoding: str = "rgb8", n: int = 5, topic: str = "/cam0/image_raw",
              info_topic: Optional[str] = "/cam0/camera_info", frame_id: str = "cam0_optical", w: int = W,
              h: int = H, model: str = "plumb_bob", d: Sequence[float] = (0.01, -0.002, 0, 0, 0),
              raw_images: Optional[Iterable[bytes]] = None, extra_topics: Sequence[str] = (), first: int = 0) -> Path:
    """A recording with ``n`` images on ``topic`` (log time ``T0 + i * STEP``, header stamp
    ``+ STAMP_OFFSET``) and a CameraInfo per image on ``info_topic``.

    ``kind``: ``"ros1"`` (a ``.bag`` file), ``"ros2"`` (sqlite3) or ``"mcap"`` (MCAP storage).
    ``raw_images``: serialised payloads to write instead of the images (corrupt-data tests).
    ``first``: the index of the first frame (a split recording: frames ``first ... first + n - 1``).
    """
    from rosbags.typesys import Stores, get_typestore

    ros1 = kind == "ros1"
    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    ser = ts.serialize_ros1 if ros1 else ts.serialize_cdr
    img_type = "sensor_msgs/msg/CompressedImage" if encoding in ("jpeg", "png") else "sensor_msgs/msg/Image"
    if ros1:
        from rosbags.rosbag1 import Writer as W1

        writer = W1(path)
    else:
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as W2

        writer = W2(path, version=9, storage_plugin=StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3)
    raws = list(raw_images) if raw_images is not None else None
    with writer as wr:
        ci = wr.add_connection(topic, img_type, typestore=ts)
        cinfo = wr.add_connection(info_topic, "sensor_msgs/msg/CameraInfo", typestore=ts) if info_topic else None
        extra = [wr.add_connection(t, "sensor_msgs/msg/Image", typestore=ts) for t in extra_topics]
        for i in range(first, first + n):
            t = T0 + i * STEP
            hdr = header(ts, t + STAMP_OFFSET, frame_id, ros1)
            if cinfo is not None:
                wr.write(cinfo, t, ser(info_msg(ts, hdr, ros1, model, d, w, h), "sensor_msgs/msg/CameraInfo"))
            data = raws[i - first] if raws is not None and i - first < len(raws) and raws[i - first] is not None else \
                ser(image_msg(ts, hdr, frame_rgb(i, w, h), encoding), img_type)
            wr.write(ci, t + 1, data)
            for c in extra:
                wr.write(c, t + 2, ser(image_msg(ts, hdr, frame_rgb(i, w, h), "mono8"), "sensor_msgs/msg/Image"))
    return path
