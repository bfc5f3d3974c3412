"""Robot recordings in and out (issue 27): ROS 1 / ROS 2 (sqlite3, MCAP) bags and MCAP files written here
with rosbags, read by dac_models.infer.recording, predicted with a tiny untrained model, written back."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("rosbags")
torch = pytest.importorskip("torch")

from recording_bags import STAMP_OFFSET, STEP, T0, H, W, frame_rgb, write_bag  # noqa: E402

import camgeo  # noqa: E402
from dac_models.infer import _ros_msgs as msgs  # noqa: E402
from dac_models.infer.recording import (  # noqa: E402
    Recording,
    RecordingError,
    RecordingInterrupted,
    depth_topic,
    is_recording,
    predict_recording,
    read_recording,
)

TOPIC = "/cam0/image_raw"


@pytest.fixture(scope="module")
def dac(one_torch_thread):
    from dac_models.factory import create_model
    from dac_models.infer import DepthAnyCamera

    torch.manual_seed(0)
    return DepthAnyCamera(create_model("dac_tiny"), device="cpu", precision="fp32")


def _bag(tmp_path: Path, kind: str, **kw) -> Path:
    name = {"ros1": "in.bag", "ros2": "in_ros2", "mcap": "in_mcap"}[kind]
    return write_bag(tmp_path / name, kind=kind, **kw)


def _read_all(path: Path, topic: str):
    with Recording(path) as rec:
        return [(t, m) for t, m, _ in rec.messages(topic)]


@pytest.mark.parametrize("kind, encoding", [("ros1", "rgb8"), ("ros1", "bgr8"), ("ros1", "jpeg"), ("ros2", "mono8"),
                                            ("ros2", "png"), ("ros2", "rgba8"), ("mcap", "bgr8"), ("mcap", "mono16"),
                                            ("mcap", "jpeg"), ("ros1", "bayer_rggb8"), ("ros2", "bayer_gbrg8"),
                                            ("mcap", "yuv422"), ("ros2", "rgb16")])
def test_images_decode_to_rgb_with_their_stamps(tmp_path, kind, encoding):
    path = _bag(tmp_path, kind, encoding=encoding, n=3)
    frames = list(read_recording(path, TOPIC))
    assert [f.index for f in frames] == [0, 1, 2]
    for i, f in enumerate(frames):
        want = frame_rgb(i)
        if encoding in ("mono8", "mono16"):
            want = np.repeat(want[..., 1:2], 3, axis=2)
        assert f.image.shape == (H, W, 3) and f.image.dtype == np.uint8
        if encoding in ("jpeg", "yuv422"):  # lossy (chroma shared by two pixels): close to the source, not equal
            assert np.abs(f.image.astype(int) - want).mean() < 6
        elif encoding.startswith("bayer"):  # demosaiced: two of three colours interpolated
            inner = (slice(2, -2), slice(2, -2))
            assert np.abs(f.image[inner].astype(int) - want[inner]).mean() < 6
        else:
            np.testing.assert_array_equal(f.image, want)
        assert f.stamp_ns == T0 + i * STEP + STAMP_OFFSET
        assert f.log_ns == T0 + i * STEP + 1
        assert f.frame_id == "cam0_optical"


@pytest.mark.parametrize("pattern", ["RGGB", "BGGR", "GBRG", "GRBG"])
@pytest.mark.parametrize("bits", [8, 16])
def test_bayer_patterns_demosaic_to_their_colours(pattern, bits):
    """A flat colour seen through each colour-filter layout comes back as that colour (a swapped OpenCV
    pattern name would swap red and blue or mix green in)."""
    from types import SimpleNamespace

    from recording_bags import bayer_mosaic

    from dac_models.infer._ros_msgs import IMAGE, decode_image

    rgb = np.zeros((8, 10, 3), np.uint16) + np.array([200, 100, 30], np.uint16)
    mosaic = bayer_mosaic(rgb * (257 if bits == 16 else 1), pattern)
    data = mosaic.astype("<u2").view(np.uint8) if bits == 16 else mosaic.astype(np.uint8)
    msg = SimpleNamespace(encoding=f"bayer_{pattern.lower()}{bits}", height=8, width=10, step=10 * bits // 8,
                          is_bigendian=0, data=data.reshape(-1))
    out = decode_image(msg, IMAGE)
    assert out.shape == (8, 10, 3) and out.dtype == np.uint8
    np.testing.assert_array_equal(out[2:-2, 2:-2], np.broadcast_to([200, 100, 30], (4, 6, 3)))


@pytest.mark.parametrize("encoding, order", [("yuv422", "UYVY"), ("uyvy", "UYVY"), ("yuv422_yuy2", "YUYV"),
                                             ("yuyv", "YUYV"), ("nv21", "NV21")])
def test_yuv_encodings_follow_bt601(encoding, order):
    """Y 150, U 110, V 180 is RGB (239, 121, 120) by the BT.601 studio-swing formula, whichever byte order."""
    from types import SimpleNamespace

    from dac_models.infer._ros_msgs import IMAGE, decode_image

    h, w = 4, 6
    Y, U, V = 150, 110, 180
    if order == "NV21":
        planes = np.concatenate([np.full((h, w), Y), np.tile([V, U], (h // 2, w // 2))]).astype(np.uint8)
        data, step = planes.reshape(-1), w
    else:
        pair = [U, Y, V, Y] if order == "UYVY" else [Y, U, Y, V]
        data, step = np.tile(pair, h * w // 2).astype(np.uint8), 2 * w
    out = decode_image(SimpleNamespace(encoding=encoding, height=h, width=w, step=step, is_bigendian=0, data=data),
                       IMAGE)
    r = 1.164 * (Y - 16) + 1.596 * (V - 128)
    g = 1.164 * (Y - 16) - 0.813 * (V - 128) - 0.391 * (U - 128)
    b = 1.164 * (Y - 16) + 2.018 * (U - 128)
    assert out.shape == (h, w, 3)
    assert np.abs(out.astype(float) - [r, g, b]).max() <= 1.5


def test_odd_sized_mosaics_and_short_yuv_buffers_are_named():
    from types import SimpleNamespace

    from dac_models.infer._ros_msgs import IMAGE, MessageError, decode_image

    odd = SimpleNamespace(encoding="bayer_rggb8", height=5, width=6, step=6, is_bigendian=0, data=np.zeros(30, np.uint8))
    with pytest.raises(MessageError, match="even width and height"):
        decode_image(odd, IMAGE)
    short = SimpleNamespace(encoding="nv21", height=4, width=6, step=6, is_bigendian=0, data=np.zeros(24, np.uint8))
    with pytest.raises(MessageError, match="needs 36 bytes, got 24"):
        decode_image(short, IMAGE)


def test_split_bags_read_as_one_recording_in_log_time_order(tmp_path):
    """Two ROS 1 bags of one drive (rosbag record --split), given in either order, are one sequence."""
    a = write_bag(tmp_path / "drive_0.bag", kind="ros1", n=3)
    b = write_bag(tmp_path / "drive_1.bag", kind="ros1", n=3, first=3)
    for paths in ([a, b], [b, a]):
        with Recording(paths) as rec:
            assert rec.paths == paths and rec.message_count(TOPIC) == 6 and str(rec) == f"{paths[0]} (+1 more)"
        frames = list(read_recording(paths, TOPIC))
        assert [f.stamp_ns for f in frames] == [T0 + i * STEP + STAMP_OFFSET for i in range(6)]
        for i, f in enumerate(frames):
            np.testing.assert_array_equal(f.image, frame_rgb(i))


def test_several_recordings_must_be_of_one_kind_and_each_given_once(tmp_path):
    a = write_bag(tmp_path / "a.bag", kind="ros1", n=1)
    b = write_bag(tmp_path / "b_ros2", kind="ros2", n=1)
    with pytest.raises(RecordingError, match=r"ROS 1 bags \(.bag\) and ROS 2 recordings cannot be read as one"):
        Recording([a, b])
    with pytest.raises(RecordingError, match="more than once"):
        Recording([a, tmp_path / "." / "a.bag"])
    with pytest.raises(RecordingError, match="does not exist"):
        Recording([a, tmp_path / "missing.bag"])
    with pytest.raises(RecordingError, match="no recording given"):
        Recording([])


def test_recordings_are_recognised_and_topics_listed(tmp_path):
    bag = _bag(tmp_path, "ros2", n=1, extra_topics=("/cam1/image_mono",))
    assert is_recording(bag) and is_recording(tmp_path / "x.bag") and is_recording(tmp_path / "x.mcap")
    assert not is_recording(tmp_path / "x.mp4") and not is_recording(tmp_path)
    with Recording(bag) as rec:
        assert rec.image_topics() == ["/cam0/image_raw", "/cam1/image_mono"]
        assert rec.camera_info_topics() == ["/cam0/camera_info"]
        assert rec.message_count(TOPIC) == 1
    assert depth_topic("/cam0/image_raw") == "/cam0/depth"
    assert depth_topic("/a/b/image/compressed") == "/a/b/image/depth"
    assert depth_topic("/image") == "/depth"


def test_every_and_time_window_pick_frames(tmp_path):
    path = _bag(tmp_path, "ros2", n=10)
    assert [f.index for f in read_recording(path, TOPIC, every=3)] == [0, 3, 6, 9]
    # log times T0 + i * 0.1 s (+1 ns); the recording starts at T0 (the first CameraInfo)
    got = list(read_recording(path, TOPIC, start=0.25, end=0.65))
    assert [f.stamp_ns for f in got] == [T0 + i * STEP + STAMP_OFFSET for i in (3, 4, 5, 6)]
    assert [f.index for f in read_recording(path, TOPIC, start=0.25, end=0.65, every=2)] == [0, 2]
    with pytest.raises(ValueError, match="end must be after start"):
        list(read_recording(path, TOPIC, start=0.5, end=0.5))
    with pytest.raises(ValueError, match="every must be a positive integer"):
        list(read_recording(path, TOPIC, every=0))


def test_an_empty_window_writes_nothing(tmp_path, dac):
    path = _bag(tmp_path, "ros2", n=3)
    with pytest.raises(RecordingError, match="no /cam0/image_raw messages between 100 s and the end"):
        predict_recording(dac, path, tmp_path / "out", image_topic=TOPIC, start=100.0)
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("kind, out_format", [("ros1", "ros2"), ("ros2", "mcap"), ("mcap", "ros2")])
def test_predict_round_trips_stamps_frame_ids_camera_info_and_depth(tmp_path, dac, kind, out_format):
    path = _bag(tmp_path, kind, encoding="bgr8", n=3)
    out = tmp_path / "out"
    s = predict_recording(dac, path, out, image_topic=TOPIC, out_format=out_format, temporal=False)
    assert s["frames"] == 3 and s["camera_source"] == "/cam0/camera_info"
    assert s["topics"] == {"depth": "/cam0/depth", "camera_info": "/cam0/camera_info"}
    if out_format == "mcap":
        assert list(out.glob("*.mcap"))
    infos = _read_all(out, "/cam0/camera_info")
    depths = _read_all(out, "/cam0/depth")
    assert len(depths) == len(infos) == 3
    src_info = _read_all(path, "/cam0/camera_info")[0][1]
    cam = msgs.camera_from_info(src_info)
    assert cam.model == "opencv" and cam.params["k1"] == pytest.approx(0.01)
    for i, ((t, d), (ti, info)) in enumerate(zip(depths, infos)):
        assert t == ti == T0 + i * STEP + 1  # the input's log time
        assert msgs.stamp_ns(d.header) == msgs.stamp_ns(info.header) == T0 + i * STEP + STAMP_OFFSET
        assert d.header.frame_id == info.header.frame_id == "cam0_optical"
        assert d.encoding == "32FC1" and (d.width, d.height) == (W, H)
        np.testing.assert_array_equal(info.k, np.asarray(getattr(src_info, "k", None) if kind != "ros1"
                                                         else src_info.K))
        assert info.distortion_model == "plumb_bob"
        ref = dac.predict(frame_rgb(i), cam)  # the same image through predict(): the same depth
        depth = msgs.depth_from_message(d)
        np.testing.assert_allclose(depth, np.where(ref.valid, ref.range, 0), rtol=1e-6, atol=0)
        assert (depth[~ref.valid] == 0).all() and (depth[ref.valid] > 0).all()


def test_a_camera_change_midway_starts_a_new_sequence_with_its_own_camera(tmp_path, dac):
    """A drive recorded in two bags whose second was taken after a recalibration to a fisheye model at
    another resolution: every frame is predicted with the camera it was taken with, the CameraInfo
    written beside each depth frame is that camera's, and the summary says where it changed."""
    a = write_bag(tmp_path / "a.bag", kind="ros1", n=2)
    b = write_bag(tmp_path / "b.bag", kind="ros1", n=2, first=2, w=80, h=60, model="equidistant",
                  d=(0.01, 0.001, 0, 0))
    notes = []
    s = predict_recording(dac, [a, b], tmp_path / "out", image_topic=TOPIC, log=notes.append)
    assert s["frames"] == 4 and s["camera"]["model"] == "opencv"
    (change,) = s["camera_changes"]
    assert change["frame"] == 2 and change["stamp_ns"] == T0 + 2 * STEP + STAMP_OFFSET
    assert change["camera"]["model"] == "kannala_brandt" and change["camera"]["width"] == 80
    assert any("the camera changed at frame 2" in n for n in notes)
    infos = [m for _, m in _read_all(tmp_path / "out", "/cam0/camera_info")]
    depths = [msgs.depth_from_message(m) for _, m in _read_all(tmp_path / "out", "/cam0/depth")]
    assert [m.distortion_model for m in infos] == ["plumb_bob", "plumb_bob", "equidistant", "equidistant"]
    assert [d.shape for d in depths] == [(H, W), (H, W), (60, 80), (60, 80)]
    assert all((d > 0).any() for d in depths)


def test_the_latest_camera_info_before_each_image_is_its_camera(tmp_path):
    """Within one bag: Recording.frames(camera_info_topic=...) pairs each image with the CameraInfo
    logged last before it (written here 1 ns before each image)."""
    path = _bag(tmp_path, "ros2", n=3)
    with Recording(path) as rec:
        frames = list(rec.frames(TOPIC, camera_info_topic="/cam0/camera_info"))
        plain = list(rec.frames(TOPIC))
    assert [f.index for f in frames] == [0, 1, 2]
    assert [msgs.stamp_ns(f.camera_info.header) for f in frames] == [f.stamp_ns for f in frames]
    assert all(f.camera_info is None for f in plain)


def test_points_are_rays_times_range_with_packed_rgb(tmp_path, dac):
    path = _bag(tmp_path, "ros2", n=2)
    out = tmp_path / "out"
    predict_recording(dac, path, out, image_topic=TOPIC, points=True, points_stride=2, temporal=False)
    (_, cloud), = _read_all(out, "/cam0/points")[:1]
    (_, dmsg), = _read_all(out, "/cam0/depth")[:1]
    assert [f.name for f in cloud.fields] == ["x", "y", "z", "rgb"] and cloud.point_step == 16
    assert msgs.stamp_ns(cloud.header) == T0 + STAMP_OFFSET and cloud.header.frame_id == "cam0_optical"
    pts = msgs.points_from_message(cloud)
    depth = msgs.depth_from_message(dmsg)[::2, ::2]
    cam = msgs.camera_from_info(_read_all(path, "/cam0/camera_info")[0][1])
    v, u = np.mgrid[0:H:2, 0:W:2]
    rays, _ = cam.unproject(np.stack([u, v], -1).astype(np.float64))
    ok = depth > 0
    assert pts.shape == (ok.sum(), 4)
    np.testing.assert_allclose(pts[:, :3], (rays * depth[..., None])[ok], rtol=1e-5, atol=1e-6)
    rgb = pts[:, 3].copy().view(np.uint32)
    want = frame_rgb(0)[::2, ::2][ok].astype(np.uint32)
    np.testing.assert_array_equal(rgb, (want[:, 0] << 16) | (want[:, 1] << 8) | want[:, 2])


def test_files_output_names_depth_by_stamp(tmp_path, dac):
    path = _bag(tmp_path, "ros2", n=4, encoding="png")
    out = tmp_path / "files"
    s = predict_recording(dac, path, out, image_topic=TOPIC, out_format="files", every=2, preview=False)
    assert s["frames"] == 2
    lines = (out / "frames.csv").read_text().splitlines()
    assert lines[0] == "index,name,stamp_ns,log_ns,frame_id" and len(lines) == 3
    for line, i in zip(lines[1:], (0, 2)):
        stamp = T0 + i * STEP + STAMP_OFFSET
        assert line == f"{i},{stamp},{stamp},{T0 + i * STEP + 1},\"cam0_optical\""
        assert (out / "depth" / f"{stamp}.png").is_file()
    assert (out / "meta.json").is_file()


def test_camera_file_replaces_camera_info(tmp_path, dac):
    path = _bag(tmp_path, "ros2", n=2, info_topic=None)
    kb = camgeo.KannalaBrandt(width=W, height=H, fx=40.0, fy=40.0, cx=31.5, cy=23.5, k1=0.01, k2=0.0, k3=0.0, k4=0.0)
    with pytest.raises(RecordingError, match=r"no camera for /cam0/image_raw: the recording has no /cam0/camera_info"):
        predict_recording(dac, path, tmp_path / "o1", image_topic=TOPIC)
    assert not (tmp_path / "o1").exists()
    s = predict_recording(dac, path, tmp_path / "o2", image_topic=TOPIC, camera=kb)
    assert s["camera_source"] == "camera" and s["camera_info_written"] == 2
    info = _read_all(tmp_path / "o2", "/cam0/camera_info")[0][1]
    assert info.distortion_model == "equidistant" and msgs.camera_from_info(info) == kb
    # a model ROS has no CameraInfo for: depth, no camera_info (the camera is in the metadata)
    ds = camgeo.DoubleSphere(width=W, height=H, fx=30.0, fy=30.0, cx=31.5, cy=23.5, xi=-0.1, alpha=0.55)
    notes = []
    s = predict_recording(dac, path, tmp_path / "o3", image_topic=TOPIC, camera=ds, log=notes.append)
    assert s["camera_info_written"] == 0 and any("no ROS CameraInfo model" in n for n in notes)
    assert len(_read_all(tmp_path / "o3", "/cam0/depth")) == 2


def test_missing_topic_names_the_image_topics(tmp_path, dac):
    path = _bag(tmp_path, "ros1", n=1, extra_topics=("/cam1/image",))
    with pytest.raises(RecordingError) as e:
        predict_recording(dac, path, tmp_path / "o", image_topic="/cam2/image")
    text = str(e.value)
    assert "\n" not in text and "'/cam2/image' is not in the recording" in text
    assert "its image topics: /cam0/image_raw, /cam1/image" in text
    with pytest.raises(RecordingError, match="is a sensor_msgs/msg/CameraInfo topic, not images"):
        predict_recording(dac, path, tmp_path / "o", image_topic="/cam0/camera_info")
    assert not (tmp_path / "o").exists()


def test_corrupt_and_truncated_recordings_are_clear_errors(tmp_path, dac):
    garbage = tmp_path / "garbage.bag"
    garbage.write_bytes(b"#ROSBAG V2.0\n" + bytes(range(256)) * 4)
    with pytest.raises(RecordingError, match="cannot be read .*corrupt or truncated"):
        Recording(garbage)
    for kind in ("ros1", "mcap"):
        (tmp_path / kind).mkdir()
        src = _bag(tmp_path / kind, kind, n=4)
        f = src if kind == "ros1" else next(src.glob("*.mcap"))
        cut = tmp_path / f"cut_{kind}{f.suffix}"
        cut.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
        with pytest.raises(RecordingError, match="corrupt or truncated"):
            predict_recording(dac, cut, tmp_path / f"o_{kind}", image_topic=TOPIC)
        assert not (tmp_path / f"o_{kind}").exists()
    # a ROS 2 bag folder whose sqlite3 file was cut short
    folder = _bag(tmp_path, "ros2", n=20)
    db = next(folder.glob("*.db3"))
    db.write_bytes(db.read_bytes()[: db.stat().st_size // 2])
    with pytest.raises(RecordingError, match="cannot be read .*malformed.*corrupt or truncated"):
        predict_recording(dac, folder, tmp_path / "o_db3", image_topic=TOPIC)
    assert not (tmp_path / "o_db3").exists()
    with pytest.raises(RecordingError, match="does not exist"):
        Recording(tmp_path / "none.bag")


def test_damage_midway_keeps_a_readable_output_and_says_so(tmp_path, dac):
    path = _bag(tmp_path, "ros2", n=5, raw_images=[None, None, b"\x00\x01\x00\x00garbage"])
    out = tmp_path / "out"
    with pytest.raises(RecordingError, match=r"corrupt or truncated.*out holds the 2 frame\(s\) before it"):
        predict_recording(dac, path, out, image_topic=TOPIC)
    assert [msgs.stamp_ns(m.header) for _, m in _read_all(out, "/cam0/depth")] == \
        [T0 + i * STEP + STAMP_OFFSET for i in (0, 1)]
    # damaged from the first image on: nothing written, the output removed
    path2 = write_bag(tmp_path / "in2", n=2, raw_images=[None, b"\x00\x01\x00\x00garbage"])
    shutil.rmtree(out)
    with pytest.raises(RecordingError, match="holds the 1 frame"):
        predict_recording(dac, path2, out, image_topic=TOPIC)
    with pytest.raises(FileExistsError, match="exists already"):
        predict_recording(dac, path2, out, image_topic=TOPIC)


def test_first_image_undecodable_removes_the_output(tmp_path, dac):
    from recording_bags import header, image_msg
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    bad = image_msg(ts, header(ts, T0, "cam", False), frame_rgb(0), "jpeg")
    bad = type(bad)(header=bad.header, format="jpeg", data=np.zeros(10, np.uint8))
    path = write_bag(tmp_path / "in", n=2, encoding="jpeg", raw_images=[ts.serialize_cdr(bad, bad.__msgtype__)])
    with pytest.raises(RecordingError, match="message 0 .*cannot be decoded"):
        predict_recording(dac, path, tmp_path / "out", image_topic=TOPIC)
    assert not (tmp_path / "out").exists()


def test_ctrl_c_leaves_a_valid_bag(tmp_path, dac):
    path = _bag(tmp_path, "ros2", n=6)
    out = tmp_path / "out"
    seen = []

    def stop_after_two(pred, frame):
        seen.append(frame.index)
        if len(seen) == 2:
            raise KeyboardInterrupt

    with pytest.raises(RecordingInterrupted) as e:
        predict_recording(dac, path, out, image_topic=TOPIC, points=True, on_frame=stop_after_two)
    assert e.value.frames == 2 and isinstance(e.value, KeyboardInterrupt)
    assert (out / "metadata.yaml").is_file()
    with Recording(out) as rec:
        assert rec.message_count("/cam0/depth") == rec.message_count("/cam0/points") == 2
    assert len(_read_all(out, "/cam0/depth")) == 2


def test_camera_info_models():
    from recording_bags import header, info_msg
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    hdr = header(ts, 0, "c", False)
    rat = msgs.camera_from_info(info_msg(ts, hdr, False, "rational_polynomial", (0.1, 0.01, 0, 0, 0, 0.02, 0, 0)))
    assert rat.model == "opencv" and rat.params["k4"] == pytest.approx(0.02)
    eq = msgs.camera_from_info(info_msg(ts, hdr, False, "equidistant", (0.1, 0.01, 0.001, 0.0)))
    assert eq.model == "kannala_brandt" and eq.params["k3"] == pytest.approx(0.001)
    pin = msgs.camera_from_info(info_msg(ts, hdr, False, "plumb_bob", (0, 0, 0, 0, 0)))
    assert pin.model == "pinhole" and pin.params["fx"] == pytest.approx(0.9 * W)
    assert pin.params["cx"] == pytest.approx((W - 1) / 2)  # ROS pixels are OpenCV's: no shift
    # written back from a camera: the same camera
    for cam in (rat, eq, pin):
        assert msgs.camera_from_info(msgs.info_message(ts, cam, hdr)) == cam
    with pytest.raises(msgs.MessageError, match="distortion_model 'double_sphere' is not supported"):
        msgs.camera_from_info(info_msg(ts, hdr, False, "double_sphere", (0.1, 0.5)))
    zero = info_msg(ts, hdr, False)
    zero.k[:] = 0
    with pytest.raises(msgs.MessageError, match="no calibration"):
        msgs.camera_from_info(zero)


def test_unsupported_encoding_is_named(tmp_path):
    from recording_bags import header
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    msg = ts.types["sensor_msgs/msg/Image"](header=header(ts, 0, "c", False), height=2, width=2, encoding="32FC1",
                                            is_bigendian=0, step=8, data=np.zeros(16, np.uint8))
    with pytest.raises(msgs.MessageError, match="'32FC1' is not supported .*rgb8.*bayer_rggb8"):
        msgs.decode_image(msg, msgs.IMAGE)
    short = ts.types["sensor_msgs/msg/Image"](header=msg.header, height=2, width=2, encoding="rgb8", is_bigendian=0,
                                              step=6, data=np.zeros(7, np.uint8))
    with pytest.raises(msgs.MessageError, match="needs 12 bytes, got 7"):
        msgs.decode_image(short, msgs.IMAGE)


def test_rerun_file_holds_image_depth_and_points(tmp_path, dac):
    pytest.importorskip("rerun")
    from rerun.chunk import RrdReader

    from dac_models.infer.recording_rerun import RerunLogger

    path = _bag(tmp_path, "mcap", n=3)
    rrd = tmp_path / "view.rrd"
    logger = RerunLogger(TOPIC, save=rrd, points_stride=4)
    predict_recording(dac, path, tmp_path / "out", image_topic=TOPIC, on_frame=logger)
    logger.close()
    assert logger.frames == 3 and rrd.stat().st_size > 0
    rows = {}
    for chunk in RrdReader(rrd).stream().to_chunks():
        rows[str(chunk.entity_path)] = rows.get(str(chunk.entity_path), 0) + chunk.num_rows
    assert {k: rows.get(k) for k in ("/cam0/image", "/cam0/depth", "/cam0/points")} == \
        {"/cam0/image": 3, "/cam0/depth": 3, "/cam0/points": 3}
