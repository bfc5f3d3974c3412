"""``dac predict RECORDING``: the command line of issue 27 (recordings in and out)."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("rosbags")
pytest.importorskip("torch")

from recording_bags import STAMP_OFFSET, STEP, T0, W, write_bag  # noqa: E402

from dac_models import cli  # noqa: E402
from dac_models.infer import _ros_msgs as msgs  # noqa: E402
from dac_models.infer.recording import Recording  # noqa: E402

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _run(capsys, *argv):
    rc = cli.main(["predict", *map(str, argv)])
    out, err = capsys.readouterr()
    return rc, out, err


def test_predict_a_bag_with_points_every_and_a_window(tmp_path, capsys):
    bag = write_bag(tmp_path / "in.bag", kind="ros1", encoding="bgr8", n=8)
    out = tmp_path / "out"
    rc, stdout, err = _run(capsys, bag, "--random-init", "-o", out, "--points", "--points-stride", "4", "--every", "2",
                           "--start", "0.15", "--end", "0.75", "--no-progress")
    assert rc == 0, err
    assert "image topic /cam0/image_raw (the recording's only one)" in stdout
    assert "wrote 3 frame(s) of /cam0/image_raw" in stdout and "/cam0/depth, /cam0/camera_info, /cam0/points" in stdout
    # the window [0.15 s, 0.75 s) holds images 2..7 (log times i * 0.1 s + 1 ns), every 2nd: 2, 4, 6
    with Recording(out) as rec:
        depth = [(t, m) for t, m, _ in rec.messages("/cam0/depth")]
        clouds = [m for _, m, _ in rec.messages("/cam0/points")]
        assert rec.message_count("/cam0/camera_info") == 3
    assert [t for t, _ in depth] == [T0 + i * STEP + 1 for i in (2, 4, 6)]
    assert [msgs.stamp_ns(m.header) for _, m in depth] == [T0 + i * STEP + STAMP_OFFSET for i in (2, 4, 6)]
    assert all(m.header.frame_id == "cam0_optical" for _, m in depth)
    assert all(0 < c.width <= (W // 4) * (48 // 4) for c in clouds)
    import yaml

    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    meta = json.loads(info["custom_data"]["dac_models"])
    assert meta["image_topic"] == "/cam0/image_raw" and meta["untrained_model"] is True
    assert meta["camera"]["model"] == "opencv" and meta["depth"].startswith("range along the ray, metres")


def test_split_bags_are_predicted_as_one_sequence(tmp_path, capsys):
    a = write_bag(tmp_path / "drive_0.bag", kind="ros1", n=2)
    b = write_bag(tmp_path / "drive_1.bag", kind="ros1", n=2, first=2)
    out = tmp_path / "out"
    rc, stdout, err = _run(capsys, a, b, "--random-init", "-o", out, "--no-progress")
    assert rc == 0, err
    assert "wrote 4 frame(s) of /cam0/image_raw" in stdout
    with Recording(out) as rec:
        stamps = [msgs.stamp_ns(m.header) for _, m, _ in rec.messages("/cam0/depth")]
    assert stamps == [T0 + i * STEP + STAMP_OFFSET for i in range(4)]
    import yaml

    info = yaml.safe_load((out / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert json.loads(info["custom_data"]["dac_models"])["source"] == [str(a), str(b)]


def test_mcap_output_and_rerun_file(tmp_path, capsys):
    pytest.importorskip("rerun")
    bag = write_bag(tmp_path / "in", kind="ros2", encoding="jpeg", n=2)
    rrd = tmp_path / "view.rrd"
    rc, stdout, err = _run(capsys, bag, "--random-init", "-o", tmp_path / "out", "--out-format", "mcap",
                           "--image-topic", "/cam0/image_raw", "--camera-info-topic", "/cam0/camera_info",
                           "--rerun-save", rrd, "--per-frame", "--no-progress")
    assert rc == 0, err
    assert list((tmp_path / "out").glob("*.mcap")) and rrd.stat().st_size > 0
    assert f"rerun view in {rrd}" in stdout
    with Recording(tmp_path / "out") as rec:
        assert rec.message_count("/cam0/depth") == 2


def test_camera_file_for_a_bag_without_camera_info(tmp_path, capsys):
    bag = write_bag(tmp_path / "in", kind="mcap", encoding="mono8", n=2, info_topic=None)
    rc, _, err = _run(capsys, bag, "--random-init", "-o", tmp_path / "o1")
    assert rc == 1 and len(err.strip().splitlines()) == 1
    assert "no camera for /cam0/image_raw" in err and "--camera-info-topic TOPIC" in err and "--camera FILE" in err
    assert "CameraInfo topics: none" in err and not (tmp_path / "o1").exists()
    cam = tmp_path / "cam.json"
    import camgeo

    camgeo.save_camera(camgeo.Pinhole(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5), cam)
    rc, stdout, err = _run(capsys, bag, "--random-init", "-o", tmp_path / "o2", "--camera", cam, "--no-progress")
    assert rc == 0, err
    with Recording(tmp_path / "o2") as rec:
        info = next(m for _, m, _ in rec.messages("/cam0/camera_info"))
    assert info.distortion_model == "plumb_bob" and float(info.k[0]) == 50.0


def test_errors_are_one_line(tmp_path, capsys):
    bag = write_bag(tmp_path / "in.bag", kind="ros1", n=1, extra_topics=("/cam1/image",))
    rc, _, err = _run(capsys, bag, "--random-init", "-o", tmp_path / "o", "--image-topic", "/cam9/image")
    assert rc == 1 and len(err.strip().splitlines()) == 1
    assert "'/cam9/image' is not in the recording; its image topics: /cam0/image_raw, /cam1/image" in err
    rc, _, err = _run(capsys, bag, "--random-init", "-o", tmp_path / "o")
    assert rc == 2 and "--image-topic is needed" in err and "/cam0/image_raw, /cam1/image" in err
    (tmp_path / "exists").mkdir()
    rc, _, err = _run(capsys, bag, "--random-init", "-o", tmp_path / "exists", "--image-topic", "/cam0/image_raw")
    assert rc == 1 and "exists already" in err
    cut = tmp_path / "cut.bag"
    cut.write_bytes(bag.read_bytes()[:200])
    rc, _, err = _run(capsys, cut, "--random-init", "-o", tmp_path / "o", "--image-topic", "/cam0/image_raw")
    assert rc == 1 and "cannot be read" in err and "corrupt or truncated" in err and not (tmp_path / "o").exists()
    img = tmp_path / "a.png"
    import cv2

    cv2.imwrite(str(img), np.zeros((8, 8, 3), np.uint8))
    rc, _, err = _run(capsys, img, "--random-init", "-o", tmp_path / "o", "--image-topic", "/x")
    assert rc == 2 and "--image-topic is for recordings" in err
    rc, _, err = _run(capsys, img, "--random-init", "-o", tmp_path / "o")
    assert rc == 2 and "--camera" in err and "required" in err
    rc, _, err = _run(capsys, bag, img, "--random-init", "-o", tmp_path / "o")
    assert rc == 2 and "a recording is predicted without other inputs" in err
    with pytest.raises(SystemExit) as e:
        cli.main(["predict", str(bag), "-o", str(tmp_path / "o"), "--start", "-1"])
    assert e.value.code == 2 and "--start must be seconds >= 0" in capsys.readouterr().err


def test_help_names_the_recording_flags(capsys):
    with pytest.raises(SystemExit):
        cli.main(["predict", "--help"])
    text = capsys.readouterr().out
    for flag in ("--image-topic", "--camera-info-topic", "--out-format", "--points", "--every", "--start", "--end",
                 "--rerun", "--rerun-save", "--per-frame"):
        assert flag in text


@pytest.mark.parametrize("flag, temporal", [([], True), (["--per-frame"], False)])
def test_per_frame_reaches_every_sequence(tmp_path, capsys, monkeypatch, flag, temporal):
    import cv2

    import camgeo
    from dac_models.infer import video

    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(2):
        cv2.imwrite(str(frames / f"f{i}.png"), np.full((48, 64, 3), 40 * i, np.uint8))
    cam = tmp_path / "cam.json"
    camgeo.save_camera(camgeo.Pinhole(width=64, height=48, fx=50.0, fy=50.0, cx=31.5, cy=23.5), cam)
    seen = []
    monkeypatch.setattr(video, "write_sequence", lambda *a, **kw: seen.append(kw["temporal"]) or {})
    rc, _, err = _run(capsys, frames, "--sequence", "--camera", cam, "--random-init", "-o", tmp_path / "o",
                      "--no-progress", *flag)
    assert rc == 0, err
    assert seen == [temporal]


@pytest.mark.parametrize("flag, temporal", [([], True), (["--per-frame"], False)])
def test_per_frame_reaches_a_recording(tmp_path, capsys, monkeypatch, flag, temporal):
    from dac_models.infer import video

    real, seen = video.predict_video, []

    def spy(*a, **kw):
        seen.append(kw["temporal"])
        return real(*a, **kw)

    monkeypatch.setattr(video, "predict_video", spy)
    bag = write_bag(tmp_path / "in", kind="ros2", n=2)
    rc, _, err = _run(capsys, bag, "--random-init", "-o", tmp_path / "o", "--no-progress", *flag)
    assert rc == 0, err
    assert seen == [temporal]
