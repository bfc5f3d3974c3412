"""Videos, frame folders, globs and streams: FrameSource, predict_video, SequenceWriter and ``dac predict``.

The videos are a few frames written by ``cv2.VideoWriter`` into ``tmp_path`` (``mp4v`` when
the installed OpenCV encodes it, else ``MJPG`` in an ``.avi``); the model is a tiny random
``dac_tiny``.  Decoding is lossy, so every comparison is against the frames as decoded.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
cv2 = pytest.importorskip("cv2")

import camgeo  # noqa: E402
import dac_models  # noqa: E402
from dac_models import cli, infer  # noqa: E402
from dac_models.data.io import read_png16, write_rgb  # noqa: E402
from dac_models.data.render import render_view  # noqa: E402
from dac_models.infer import DepthAnyCamera  # noqa: E402
from dac_models.infer.video import FrameSource, prefetch, write_sequence  # noqa: E402
from dac_models.infer.writers import SequenceWriter, quantize_depth  # noqa: E402

CAM = camgeo.Pinhole(width=64, height=48, fx=45, fy=45, cx=31.5, cy=23.5)
N = 5


def write_video(path, frames, fps=12.0):
    """Write RGB frames; returns the path actually written (mp4v, else MJPG .avi)."""
    for codec, p in (("mp4v", path.with_suffix(".mp4")), ("MJPG", path.with_suffix(".avi"))):
        vw = cv2.VideoWriter(str(p), cv2.VideoWriter_fourcc(*codec), fps, (frames[0].shape[1], frames[0].shape[0]))
        if vw.isOpened():
            for f in frames:
                vw.write(np.ascontiguousarray(f[..., ::-1]))
            vw.release()
            return p
        vw.release()
    pytest.skip("this OpenCV build encodes neither mp4v nor MJPG")


@pytest.fixture(scope="module")
def media(tmp_path_factory):
    root = tmp_path_factory.mktemp("video")
    frames = [render_view(CAM, seed=20 + i).image for i in range(N)]
    video = write_video(root / "clip", frames)
    folder = root / "frames"
    for i, f in enumerate(frames):  # natural order: frame_9 before frame_10
        write_rgb(folder / f"frame_{[0, 1, 2, 9, 10][i]}.png", f)
    camgeo.save_camera(CAM, root / "cam.json")
    torch.manual_seed(0)
    net = dac_models.create_model("dac_tiny").eval()
    weights = infer.save_model(net, root / "w" / "tiny.safetensors")
    return {"root": root, "frames": frames, "video": video, "folder": folder, "net": net, "weights": weights}


@pytest.fixture(scope="module")
def dac(media):
    return DepthAnyCamera(media["net"], device="cpu", precision="fp32")


# ------------------------------------------------------------------ sources
def test_frame_sources(media):
    v = FrameSource(media["video"])
    assert v.kind == "video" and v.name == "clip" and v.fps == pytest.approx(12.0) and v.count() == N
    decoded = list(v)
    assert [f.index for f in decoded] == list(range(N)) and decoded[3].name == "clip_000003"
    assert all(f.image.shape == (48, 64, 3) and f.image.dtype == np.uint8 for f in decoded)
    # lossy, but the same picture (and RGB, not BGR)
    assert np.abs(decoded[0].image.astype(int) - media["frames"][0].astype(int)).mean() < 12
    d = FrameSource(media["folder"])
    assert [f.name for f in d] == ["frame_0", "frame_1", "frame_2", "frame_9", "frame_10"] and len(d) == N
    np.testing.assert_array_equal(next(iter(d)).image, media["frames"][0])
    g = FrameSource(str(media["folder"] / "frame_1*.png"))
    assert [f.name for f in g] == ["frame_1", "frame_10"]
    it = FrameSource(iter(media["frames"][:2]))
    assert it.count() is None and [f.name for f in it] == ["frame_000000", "frame_000001"]
    # shards partition the sequence, skipped video frames are never converted
    shards = [list(v.frames(shard=(r, 2))) for r in range(2)]
    assert [f.index for f in shards[0]] == [0, 2, 4] and [f.index for f in shards[1]] == [1, 3]
    np.testing.assert_array_equal(shards[1][1].image, decoded[3].image)


def test_frame_source_errors(media, tmp_path):
    with pytest.raises(ValueError, match="nothing_here"):
        FrameSource(tmp_path / "nothing_here.mp4")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="empty.*no images"):
        FrameSource(tmp_path / "empty")
    with pytest.raises(ValueError, match="matches no image"):
        FrameSource(str(tmp_path / "*.png"))
    bad = tmp_path / "broken.mp4"
    bad.write_bytes(b"this is not a video")
    with pytest.raises(ValueError, match="broken.mp4"):
        FrameSource(bad)
    with pytest.raises(TypeError, match="iterable"):
        FrameSource(3)
    with pytest.raises(ValueError, match="shard"):
        list(FrameSource(media["folder"]).frames(shard=(2, 2)))


def test_prefetch_keeps_order_and_reraises():
    assert list(prefetch(iter(range(50)), 3)) == list(range(50))

    def broken():
        yield 1
        raise OSError("disk gone")

    with pytest.raises(OSError, match="disk gone"):
        list(prefetch(broken(), 2))
    g = prefetch(iter(range(10 ** 6)), 2)
    assert next(g) == 0
    g.close()  # stops the reader thread


# ------------------------------------------------------------------ predict_video
def test_predict_video_equals_per_frame_predict_and_reuses_the_plan(media, dac):
    dac.plans.clear()
    builds = dac.plans.builds
    preds = list(dac.predict_video(media["video"], CAM, pitch=0.05, temporal=False))
    assert dac.plans.builds == builds + 1 and len(preds) == N
    decoded = [f.image for f in FrameSource(media["video"])]
    for i, p in enumerate(preds):
        assert p.frame.index == i and p.frame.name == f"clip_{i:06d}"
        one = dac.predict(decoded[i], CAM, pitch=0.05)
        np.testing.assert_array_equal(p.range, one.range)
        np.testing.assert_array_equal(p.valid, one.valid)
    # shards together are the whole run; a batch of frames gives the same depth
    parts = [list(dac.predict_video(media["video"], CAM, pitch=0.05, shard=(r, 2), temporal=False)) for r in range(2)]
    merged = sorted(parts[0] + parts[1], key=lambda p: p.frame.index)
    for a, b in zip(merged, preds):
        np.testing.assert_array_equal(a.range, b.range)
    batched = list(dac.predict_video(media["folder"], CAM, pitch=0.05, batch_size=2, prefetch_frames=0,
                                     temporal=False))
    single = list(dac.predict_video(media["folder"], CAM, pitch=0.05, temporal=False))
    for a, b in zip(batched, single):
        assert np.array_equal(a.valid, b.valid)
        np.testing.assert_allclose(a.range, b.range, rtol=1e-4, atol=1e-6)


def test_temporal_scale_is_on_by_default_for_every_source(media, dac, tmp_path):
    """The default path stabilises the scale: each frame is the per-frame prediction times the factor
    it records (``p.temporal``), for videos, folders and iterables alike; ``temporal=False`` records none."""
    from dac_models.data.render import Pose, render, sample_scene

    scene = sample_scene(np.random.default_rng(1))
    lo, hi = scene.room
    walk = [render(scene, CAM, Pose.from_angles([(lo[0] + hi[0]) / 2 + 0.05 * i, hi[1] - 1.2, (lo[2] + hi[2]) / 2],
                                                 0.03 * i)).image for i in range(5)]
    for source, n in ((media["video"], N), (media["folder"], N), (walk, 5)):
        got = list(dac.predict_video(iter(source) if source is walk else source, CAM))
        assert len(got) == n and got[0].temporal.source == "first" and got[0].temporal.scale == 1.0
        assert all(p.temporal.source in ("first", "tracked", "held", "outlier", "cut") for p in got)
    assert sum(p.temporal.source == "tracked" for p in got) >= 3  # the walk is tracked frame to frame
    raw = list(dac.predict_video(iter(walk), CAM, temporal=False))
    assert all(getattr(p, "temporal", None) is None for p in raw)
    for a, b in zip(got, raw):  # each frame is the per-frame prediction times the factor it records
        np.testing.assert_array_equal(a.range, b.range * np.float32(a.temporal.scale))
        np.testing.assert_array_equal(a.z, b.z * np.float32(a.temporal.scale))
        np.testing.assert_array_equal(a.valid, b.valid)
    meta = write_sequence(dac, media["folder"], CAM, SequenceWriter(tmp_path / "on", preview=False))
    assert meta["temporal"]["mode"] == "stabilized" and len(meta["temporal"]["frames"]) == N
    assert [f["name"] for f in meta["temporal"]["frames"]] == meta["names"]
    assert json.loads((tmp_path / "on" / "meta.json").read_text())["temporal"] == meta["temporal"]
    off = write_sequence(dac, str(media["folder"] / "frame_1*.png"), CAM,
                         SequenceWriter(tmp_path / "off", preview=False), temporal=False)
    assert off["temporal"] == {"mode": "per-frame"}
    with pytest.raises(TypeError, match="temporal"):
        dac.predict_video(media["folder"], CAM, temporal="yes")


def test_predict_video_errors(media, dac):
    frames = [media["frames"][0], media["frames"][1][:, :60]]
    with pytest.raises(ValueError, match="frame frame_000001.*64x48|64x48.*frame frame_000001"):
        list(dac.predict_video(frames, CAM))
    tele = camgeo.Pinhole(width=64, height=48, fx=1e5, fy=1e5, cx=31.5, cy=23.5)
    with pytest.raises(ValueError, match="too narrow"):
        dac.predict_video(media["folder"], tele)  # before any frame is read
    with pytest.raises(ValueError, match="batch_size"):
        dac.predict_video(media["folder"], CAM, batch_size=0)


def test_sequence_writer(media, dac, tmp_path):
    w = SequenceWriter(tmp_path / "seq", ply_every=2, fps=7, meta={"note": "test"})
    preds = list(dac.predict_video(media["folder"], CAM))
    for p in preds:
        w.write(p)
    meta = w.close()
    assert meta["frames"] == N and meta["names"][3] == "frame_9" and meta["note"] == "test"
    assert json.loads((tmp_path / "seq" / "meta.json").read_text())["preview"]["frames"] == N
    for p in preds:
        png = read_png16(tmp_path / "seq" / "depth" / f"{p.frame.name}.png")
        np.testing.assert_array_equal(png, quantize_depth(p.range, p.valid, 1000.0)[0])
    plys = sorted(q.name for q in (tmp_path / "seq" / "ply").iterdir())
    assert plys == sorted(["frame_0.ply", "frame_2.ply", "frame_10.ply"])  # frame indices 0, 2, 4
    cap = cv2.VideoCapture(str(w.preview_path))
    n = 0
    while cap.read()[0]:
        n += 1
    assert n == N and cap.get(cv2.CAP_PROP_FPS) == pytest.approx(7)
    lo, hi = meta["preview"]["colour_range_m"]
    assert 0 < lo < hi  # one colour scale for the whole sequence, from the first frame
    with pytest.raises(ValueError, match="preview_range"):
        SequenceWriter(tmp_path / "x", preview_range=(2, 1))
    with pytest.raises(ValueError, match="ply_every"):
        SequenceWriter(tmp_path / "x", ply_every=-1)


# ------------------------------------------------------------------ dac predict
def test_cli_predicts_a_video(media, tmp_path, capsys):
    out = tmp_path / "out"
    rc = cli.main(["predict", str(media["video"]), "--camera", str(media["root"] / "cam.json"), "--weights",
                   str(media["weights"]), "--precision", "fp32", "--ply-every", "3", "-o", str(out)])
    err = capsys.readouterr()
    assert rc == 0, err.err
    assert "frame/s" in err.err  # the tqdm bar counts frames
    seq = out / "clip"
    names = sorted(p.stem for p in (seq / "depth").iterdir())
    assert names == [f"clip_{i:06d}" for i in range(N)]
    assert sorted(p.stem for p in (seq / "ply").iterdir()) == ["clip_000000", "clip_000003"]
    meta = json.loads((seq / "meta.json").read_text())
    assert meta["frames"] == N and meta["preview"]["file"] in ("preview.mp4", "preview.avi")
    assert meta["depth_png"]["units_per_metre"] == 1000 and meta["processes"] == 1
    ref = list(DepthAnyCamera(str(media["weights"]), device="cpu", precision="fp32").predict_video(
        media["video"], CAM))
    for p in ref:
        png = read_png16(seq / "depth" / f"{p.frame.name}.png")
        np.testing.assert_array_equal(png, quantize_depth(p.range, p.valid, 1000.0)[0])


def test_cli_sequence_of_a_folder_and_a_glob(media, tmp_path, capsys):
    out = tmp_path / "out"
    rc = cli.main(["predict", str(media["folder"]), str(media["folder"] / "frame_1*.png"), "--sequence",
                   "--camera", str(media["root"] / "cam.json"), "--weights", str(media["weights"]), "--no-preview",
                   "--no-progress", "-o", str(out)])
    assert rc == 0, capsys.readouterr().err
    assert sorted(p.stem for p in (out / "frames" / "depth").iterdir()) == sorted(
        ["frame_0", "frame_1", "frame_2", "frame_9", "frame_10"])
    assert sorted(p.stem for p in (out / "frames_1" / "depth").iterdir()) == ["frame_1", "frame_10"]
    assert not list(out.glob("*/preview.*"))
    # without --sequence a folder is a set of images with the per-image files
    rc = cli.main(["predict", str(media["folder"] / "frame_1*.png"), "--camera", str(media["root"] / "cam.json"),
                   "--weights", str(media["weights"]), "--no-ply", "--no-progress", "-o", str(tmp_path / "imgs")])
    assert rc == 0
    assert sorted(p.name for p in (tmp_path / "imgs").glob("*_depth.png")) == ["frame_10_depth.png",
                                                                              "frame_1_depth.png"]


def test_cli_video_errors(media, tmp_path, capsys):
    bad = tmp_path / "broken.avi"
    bad.write_bytes(b"nope")
    rc = cli.main(["predict", str(bad), "--camera", str(media["root"] / "cam.json"), "--weights",
                   str(media["weights"]), "-o", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 1 and "broken.avi" in err and "Traceback" not in err
    rc = cli.main(["predict", str(tmp_path / "*.jpg"), "--camera", str(media["root"] / "cam.json"), "--weights",
                   str(media["weights"]), "-o", str(tmp_path / "o")])
    assert rc == 1 and "matches no image" in capsys.readouterr().err
