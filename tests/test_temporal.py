"""The scale stabiliser and the flicker measures on synthetic predicted sequences (no network).

A "prediction" here is the renderer's exact range times a known per-frame scale error (and a little
per-pixel noise), so the flicker before and after is known: the stabiliser must remove most of a
white scale jitter, keep following the true depth of a moving camera and a lasting change of the
scale, reset on a cut and survive frames without a valid pixel.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import camgeo
from dac_models.data.render import Pose, render, sample_scene
from dac_models.infer.temporal import (
    ScaleInfo,
    ScaleStabilizer,
    apply_scale,
    flicker,
    log_scale_ratios,
    static_flicker,
    static_log_medians,
)

CAM = camgeo.Pinhole(width=128, height=96, fx=80, fy=80, cx=63.5, cy=47.5)


def rays_of(cam):
    u, v = np.meshgrid(np.arange(cam.width, dtype=float), np.arange(cam.height, dtype=float))
    r, ok = cam.unproject(np.stack([u, v], -1))
    return np.where(ok[..., None], r, 0).astype(np.float32)


RAYS = rays_of(CAM)


def room(seed):
    return sample_scene(np.random.default_rng(seed))


def walk(scene, n, seed=0):
    """Poses along a straight line through the room's middle, with a gentle sway of the heading."""
    lo, hi = scene.room
    a, b = lo + (hi - lo) * [0.3, 0.0, 0.25], lo + (hi - lo) * [0.7, 0.0, 0.75]
    a[1] = b[1] = hi[1] - 1.2
    yaw = math.atan2(*(b - a)[[0, 2]])
    k = np.arange(n)
    assert scene.signed_distance(a + (b - a) * np.linspace(0, 1, n)[:, None]).min() > 0.3, "the walk hits a wall"
    return [Pose.from_angles(a + (b - a) * t / (n - 1), yaw + 0.15 * math.sin(0.3 * t), -0.05) for t in k]


@pytest.fixture(scope="module")
def moving():
    scene = room(1)  # the walk keeps 0.7 m from every surface in this room
    views = [render(scene, CAM, p) for p in walk(scene, 24)]
    return [v.image for v in views], np.stack([v.depth for v in views]), np.stack([v.valid for v in views])


def noisy(gt, valid, log_scales, seed=0, pixel_noise=0.02):
    g = np.random.default_rng(seed)
    out = gt * np.exp(np.asarray(log_scales, np.float32))[:, None, None]
    out = out * np.exp(g.normal(0, pixel_noise, gt.shape)).astype(np.float32)
    return np.where(valid, out, 0).astype(np.float32)


def run(st, preds, valid, images=None, cam=None):
    infos, outs = [], []
    for t in range(len(preds)):
        info = st.update(preds[t], valid[t], None if images is None else images[t],
                         None if images is None else RAYS, cam)
        infos.append(info)
        outs.append(preds[t] * np.float32(info.scale))
    return infos, np.stack(outs)


# ------------------------------------------------------------------ measures
def test_measures_on_known_ratios():
    g = np.random.default_rng(1)
    gt = g.uniform(1, 5, (6, 8, 10)).astype(np.float32)
    logs = np.array([0.0, 0.1, -0.2, 0.05, 0.3, 0.0])
    pred = gt * np.exp(logs)[:, None, None]
    np.testing.assert_allclose(log_scale_ratios(pred, gt), logs, atol=1e-6)
    assert flicker(pred, gt) == pytest.approx(np.std(logs), abs=1e-6)
    assert flicker(gt * 1.7, gt) == pytest.approx(0.0, abs=1e-7)  # a constant error does not flicker
    # a static camera: the log median over the pixels valid in every frame
    valid = np.ones(gt.shape, bool)
    valid[2, :4] = False  # these pixels leave the fixed set for every frame
    still = np.repeat(gt[:1], 6, axis=0) * np.exp(logs)[:, None, None]
    fixed = valid.all(0)
    np.testing.assert_allclose(static_log_medians(still, valid), np.log(np.median(gt[0][fixed])) + logs, atol=1e-6)
    assert static_flicker(still, valid) == pytest.approx(np.std(logs), abs=1e-6)
    # frames without a valid pixel are NaN / skipped; bad input is named
    masked = np.ones(gt.shape, bool)
    masked[3] = False
    r = log_scale_ratios(pred, gt, masked)
    assert np.isnan(r[3]) and np.isfinite(np.delete(r, 3)).all()
    with pytest.raises(ValueError, match="same shape"):
        flicker(pred, gt[:, :4])
    apart = np.ones(gt.shape, bool)
    apart[0, :4], apart[1, 4:] = False, False  # every pixel is invalid in some frame
    with pytest.raises(ValueError, match="no pixel is valid in every frame"):
        static_flicker(still, apart)
    with pytest.raises(ValueError, match="no frame"):
        flicker(pred, gt, np.zeros(gt.shape, bool))
    with pytest.raises(ValueError, match="pred must be"):
        flicker([], [])


# ------------------------------------------------------------------ stabiliser
def test_static_camera_jitter_is_removed_without_and_with_images(moving):
    images, gt, valid = moving
    n = 40
    gt0, v0 = np.repeat(gt[:1], n, 0), np.repeat(valid[:1], n, 0)
    jitter = np.random.default_rng(3).normal(0, 0.05, n)
    raw = noisy(gt0, v0, jitter)
    before = flicker(raw, gt0, v0)
    for imgs, cam in ((None, None), ([images[0]] * n, CAM)):
        infos, out = run(ScaleStabilizer(), raw, v0, imgs, cam)
        assert infos[0].source == "first" and infos[0].scale == 1.0
        assert {i.source for i in infos[1:]} == {"pixels" if imgs is None else "tracked"}
        after = flicker(out, gt0, v0)
        # a running mean over 40 frames of white jitter: about a third of the jitter is left
        assert after < 0.4 * before, (before, after)
        assert static_flicker(out, v0) < 0.4 * static_flicker(raw, v0)
        # the output keeps the network's own mean scale (no bias added)
        assert abs(np.mean(log_scale_ratios(out, gt0, v0)) - np.mean(jitter)) < 0.05


def test_moving_camera_follows_the_true_depth(moving):
    images, gt, valid = moving
    n = len(images)
    jitter = np.random.default_rng(4).normal(0, 0.05, n)
    raw = noisy(gt, valid, jitter)
    infos, out = run(ScaleStabilizer(), raw, valid, images, CAM)
    assert sum(i.source == "tracked" for i in infos) >= n - 2
    before, after = flicker(raw, gt, valid), flicker(out, gt, valid)
    assert after < 0.5 * before, (before, after)
    # the true median depth changes along the walk and the output follows it (it is not frozen)
    med_gt = np.array([np.median(g[v]) for g, v in zip(gt, valid)])
    med_out = np.array([np.median(o[v]) for o, v in zip(out, valid)])
    assert np.ptp(np.log(med_gt)) > 0.2
    assert np.ptp(np.log(med_out / med_gt)) < 0.5 * np.ptp(np.log(np.array(
        [np.median(r[v]) for r, v in zip(raw, valid)]) / med_gt))


def test_a_lasting_scale_change_is_followed():
    g = np.random.default_rng(5)
    gt = np.repeat(g.uniform(1, 6, (1, 24, 32)).astype(np.float32), 160, 0)
    valid = np.ones(gt.shape, bool)
    ramp = np.concatenate([np.zeros(40), np.linspace(0, 0.4, 60), np.full(60, 0.4)])  # the model's scale moves
    raw = noisy(gt, valid, ramp, pixel_noise=0.0)
    st = ScaleStabilizer(adapt=0.05)
    _, out = run(st, raw, valid)
    got = log_scale_ratios(out, gt)
    assert got[-1] > 0.4 - 0.05  # caught up within ~1/adapt frames after the change
    assert abs(got[39]) < 1e-4 and 0.0 < got[99] < 0.4  # before: untouched; during: lags, then follows


def test_a_cut_resets_and_empty_frames_are_held(moving):
    images, gt, valid = moving
    other = render(room(10), CAM, walk(room(10), 2)[0])
    imgs = list(images[:8]) + [other.image] * 4
    gts = np.concatenate([gt[:8], np.repeat(other.depth[None], 4, 0)])
    vs = np.concatenate([valid[:8], np.repeat(other.valid[None], 4, 0)])
    raw = noisy(gts, vs, [0.0] * 8 + [0.5] * 4)
    st = ScaleStabilizer()
    infos = [st.update(raw[t], vs[t], imgs[t], RAYS, CAM) for t in range(8)]
    empty = st.update(np.zeros_like(raw[0]), np.zeros_like(vs[0]), imgs[7], RAYS, CAM)
    nan = st.update(np.full_like(raw[0], np.nan), vs[0], imgs[7], RAYS, CAM)
    assert empty.source == nan.source == "held" and empty.scale == infos[-1].scale
    cut = st.update(raw[8], vs[8], imgs[8], RAYS, CAM)
    assert cut.source == "cut" and cut.scale == 1.0 and st.frames == 1
    after = [st.update(raw[t], vs[t], imgs[t], RAYS, CAM) for t in range(9, 12)]
    assert all(abs(math.log(i.scale)) < 0.05 for i in after)  # the new shot keeps its own scale
    # a jump without a cut in the images (depths only): one outlier is held, two in a row reset
    st2 = ScaleStabilizer()
    base = gt[0]
    for s, want in ((1.0, "first"), (1.0, "pixels"), (2.0, "outlier"), (2.0, "cut"), (2.0, "pixels")):
        assert st2.update(base * s, valid[0]).source == want
    st2.reset()
    assert st2.update(base, valid[0]).source == "first"


def test_apply_scale_and_errors():
    class P:
        pass

    p = P()
    p.range, p.z, p.erp_range = np.ones((2, 2), np.float32), np.ones((2, 2), np.float32), np.ones((3, 3), np.float32)
    p.__dict__["points"] = "stale"
    before = p.range
    assert apply_scale(p, 1.0).range is before  # exactly 1: untouched
    apply_scale(p, 2.0)
    assert (p.range == 2).all() and (p.z == 2).all() and (p.erp_range == 2).all() and (before == 1).all()
    assert "points" not in p.__dict__
    st = ScaleStabilizer()
    with pytest.raises(ValueError, match="range must be"):
        st.update(np.ones(3), np.ones(3, bool))
    with pytest.raises(ValueError, match="rays"):
        st.update(np.ones((4, 4)), np.ones((4, 4), bool), np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match="image must be"):
        st.update(np.ones((4, 4)), np.ones((4, 4), bool), np.zeros((5, 4, 3), np.uint8), np.zeros((4, 4, 3)))
    for kw in ({"adapt": 0}, {"max_step": -1}, {"max_points": 2}, {"min_points": 1}, {"cut_fraction": 2}):
        with pytest.raises(ValueError, match=next(iter(kw))):
            ScaleStabilizer(**kw)
    assert ScaleInfo(1.5, "tracked", 0.1, 40).to_dict() == {"scale": 1.5, "source": "tracked", "points": 40,
                                                             "step": 0.1}
