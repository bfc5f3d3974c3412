"""``--protocol dac``: the network input and the scored pixels of the paper's test loaders.

Every expected value here is written from the formulas the released test loaders implement and
from the published test configs (``configs/test/dac_*_test_<set>.json``), in float64 NumPy --
not from their code.  The protocol itself computes the sampling grid in float32 like the
loaders, so a handful of nearest samples that sit within float32 noise of a rounding boundary
may pick the neighbouring pixel here; the tests bound that count (and the offset to one pixel).
"""

from __future__ import annotations

import functools
import json
import math
import types
from pathlib import Path

import cv2
import numpy as np
import pytest

torch = pytest.importorskip("torch")

import camgeo  # noqa: E402
from dac_models.data.sample import Sample  # noqa: E402
from dac_models.data.testsets import KITTI360_CAMERAS, KITTI_INTRINSICS, NYU_INTRINSICS  # noqa: E402
from dac_models.evaluate import main  # noqa: E402
from dac_models.evaluate.paper import evaluate_paper, find_ego_masks, run_network  # noqa: E402
from dac_models.evaluate.paper_loader import PAPER_TEST_SETS, dac_sampling_grid, paper_input, patch_size  # noqa: E402

CANO = 1400
FWD = {"matterport3d": (512, 1024), "gv2": (512, 1024), "scannetpp": (500, 750), "kitti360": (700, 700),
       "nyu": (480, 640), "kitti": (300, 1000)}  # fwd_sz of the released test configs


def _cameras():
    fx, fy, cx, cy = NYU_INTRINSICS
    kfx, kfy, kcx, kcy = KITTI_INTRINSICS["2011_09_26"]
    return {
        # a ScanNet++ DSLR camera; transforms.json cx = 876.5, cy = 583.2 (pixel-corner convention)
        "scannetpp": camgeo.KannalaBrandt(width=1752, height=1168, fx=790.0, fy=791.0, cx=876.0, cy=582.7,
                                          k1=-0.03, k2=-0.005, k3=-0.002, k4=0.0001),
        "kitti360": camgeo.Mei(width=1400, height=1400, **KITTI360_CAMERAS["image_03"]),
        "nyu": camgeo.Pinhole(width=640, height=480, fx=fx, fy=fy, cx=cx, cy=cy),
        "kitti": camgeo.Pinhole(width=1242, height=375, fx=kfx, fy=kfy, cx=kcx, cy=kcy),
        "matterport3d": camgeo.Equirectangular.full(512),
    }


CAMS = _cameras()
OFFSET = {"scannetpp": 0.5}  # the authors' cx, cy minus ours (nerfstudio vs OpenCV pixel centres)


# ------------------------------------------------------------------ formulas
def _expected_patch(name, cam):
    fh, fw = FWD[name]
    if name in ("scannetpp", "kitti360"):
        pw = CANO  # 180 degrees of the 2800-wide canonical ERP
    elif name == "nyu":
        pw = int(CANO * (1.105 + 0.314) / math.pi)
    else:
        pw = int(CANO * (2 * math.atan(cam.width / 2 / cam.params["fx"]) + 0.628) / math.pi)
    return int(pw * fh / fw), pw


def _project64(name, cam, x, y, z):
    """The loaders' projections, float64: pinhole, Kannala-Brandt on acos(z), Mei with sequential tangential terms."""
    p = cam.params
    off = OFFSET.get(name, 0.0)
    if cam.model == "pinhole":
        return p["fx"] * x / z + p["cx"], p["fy"] * y / z + p["cy"]
    if cam.model == "kannala_brandt":
        th = np.arccos(z)
        td = th * (1 + p["k1"] * th ** 2 + p["k2"] * th ** 4 + p["k3"] * th ** 6 + p["k4"] * th ** 8)
        rr = np.hypot(x, y)
        return p["fx"] * td * x / rr + p["cx"] + off, p["fy"] * td * y / rr + p["cy"] + off
    a, b = x / (z + p["xi"]), y / (z + p["xi"])
    r2 = a * a + b * b
    a, b = a * (1 + p["k1"] * r2 + p["k2"] * r2 * r2), b * (1 + p["k1"] * r2 + p["k2"] * r2 * r2)
    a = a + 2 * p["p1"] * a * b + p["p2"] * (r2 + 2 * a * a)
    b = b + p["p1"] * (r2 + 2 * b * b) + 2 * p["p2"] * a * b  # uses the updated a
    return p["fx"] * a + p["cx"], p["fy"] * b + p["cy"]


@functools.lru_cache(maxsize=8)
def _sources64(name, cam, ph, pw):
    """Per patch pixel: the image (row, column) ``grid_sample(align_corners=True)`` samples, and |g| < 1."""
    hf, wf = ph / CANO * math.pi, pw / (2 * CANO) * 2 * math.pi
    la, lo = np.meshgrid(np.linspace(-hf / 2, hf / 2, ph), np.linspace(-wf / 2, wf / 2, pw), indexing="ij")
    x, y, z = np.cos(la) * np.sin(lo), np.sin(la), np.cos(la) * np.cos(lo)
    u, v = _project64(name, cam, x, y, z)
    gx, gy = (u - cam.width / 2) / (cam.width / 2), (v - cam.height / 2) / (cam.height / 2)
    col, row = (gx + 1) / 2 * (cam.width - 1), (gy + 1) / 2 * (cam.height - 1)
    return row, col, (np.abs(gx) < 1) & (np.abs(gy) < 1), u, v


def _resize_layout(name, ph, pw):
    """``resize_for_input``: the scale, the resized size and the padding, from the config."""
    fh, fw = FWD[name]
    if name in ("matterport3d", "gv2", "kitti360"):  # canonical shape cano_sz after a cano_h / h step
        ch, cw = (CANO, 2 * CANO) if name != "kitti360" else (CANO, CANO)
        s = min(fh / ch, fw / cw)
        ratio = CANO / ph * s
    else:
        s = min(fh / ph, fw / pw)
        ratio = s
    nh, nw = int(ratio * ph), int(ratio * pw)
    top, left = int((fh - nh) / 2), int((fw - nw) / 2)
    return s, nh, nw, top, left


def _nearest_index(dst, dst_size, src_size):
    """OpenCV's nearest resize: source index floor(dst / (dst_size / src_size))."""
    return np.minimum(np.floor(dst * (1.0 / (dst_size / src_size))).astype(int), src_size - 1)


def _coded_sample(name, cam, kind="range", depth=None, image=None, meta=None):
    h, w = cam.height, cam.width
    if depth is None:  # each pixel's depth encodes its index: 0.02 + (v * W + u) * 1e-5 metres
        depth = (0.02 + np.arange(h * w, dtype=np.float64).reshape(h, w) * 1e-5).astype(np.float32)
    if image is None:
        v, u = np.mgrid[0:h, 0:w]
        image = np.stack([127.5 + 110 * np.sin(u / 53.0 + c) * np.cos(v / 41.0 - c) for c in range(3)], -1)
        image = np.clip(image, 0, 255).astype(np.uint8)
    cap = {"scannetpp": 40.0, "nyu": 10.0}.get(name, 80.0)
    return Sample(image=image, depth=depth, depth_kind=kind, valid=depth > 0, camera=cam, dataset=name,
                  depth_cap=cap, meta=dict(meta or {}))


def _decode(gt, cam):
    idx = np.rint((gt.astype(np.float64) - 0.02) / 1e-5).astype(np.int64)
    return idx // cam.width, idx % cam.width


# ------------------------------------------------------------------ tests
def test_published_sizes_patches_and_scales():
    for name, ts in PAPER_TEST_SETS.items():
        assert ts.fwd_size == FWD[name] and ts.cano_size[0] == CANO
    got = {n: patch_size(PAPER_TEST_SETS[n], CAMS[n]) for n in ("scannetpp", "kitti360", "nyu", "kitti")}
    assert got == {n: _expected_patch(n, CAMS[n]) for n in got}
    assert got == {"scannetpp": (933, 1400), "kitti360": (1400, 1400), "nyu": (474, 632), "kitti": (273, 913)}


@pytest.mark.parametrize("name", ["scannetpp", "kitti360", "nyu", "kitti"])
def test_sampling_grid_is_the_loaders_formula(name):
    cam = CAMS[name]
    ph, pw = _expected_patch(name, cam)
    grid, act, lat, lon = dac_sampling_grid(cam, (ph, pw), CANO, OFFSET.get(name, 0.0))
    row, col, active, u, v = _sources64(name, cam, ph, pw)
    g = grid[0].numpy().astype(np.float64)
    c32, r32 = (g[..., 0] + 1) / 2 * (cam.width - 1), (g[..., 1] + 1) / 2 * (cam.height - 1)
    a = act.numpy()
    assert (a != active).sum() <= 2  # only pixels within float32 noise of the image border
    err = np.maximum(np.abs(c32 - col), np.abs(r32 - row))[a & active]
    # float32 like the loaders; acos(z) in float32 loses precision near the optical axis (up to 0.03 px there)
    assert np.quantile(err, 0.999) < 2e-3 and err.max() < 0.05
    # the loaders' normalisation samples column u (W - 1) / W, not u: up to half a pixel off at the edges
    np.testing.assert_allclose(col, u * (cam.width - 1) / cam.width, atol=1e-9)
    # linspace rows / columns include both ends of the window
    assert lat[0] == np.float32(-ph / CANO * math.pi / 2) and lat[-1] == np.float32(ph / CANO * math.pi / 2)
    assert lon[-1] == np.float32(pw / (2 * CANO) * math.pi)
    if cam.model in ("pinhole", "kannala_brandt"):  # these formulas are camgeo's models (+ the nerfstudio offset)
        hf, wf = ph / CANO * math.pi, pw / CANO * math.pi
        la, lo = np.meshgrid(np.linspace(-hf / 2, hf / 2, ph), np.linspace(-wf / 2, wf / 2, pw), indexing="ij")
        rays = np.stack([np.cos(la) * np.sin(lo), np.sin(la), np.cos(la) * np.cos(lo)], -1)
        uv, ok = cam.project(rays)
        np.testing.assert_allclose(uv[..., 0][active] + OFFSET.get(name, 0.0), u[active], atol=1e-6)
    else:  # their Mei adds the tangential terms one after the other: not camgeo's (OpenCV's) order
        hf = math.pi
        la, lo = np.meshgrid(np.linspace(-hf / 2, hf / 2, ph), np.linspace(-hf / 2, hf / 2, pw), indexing="ij")
        uv, _ = cam.project(np.stack([np.cos(la) * np.sin(lo), np.sin(la), np.cos(la) * np.cos(lo)], -1))
        assert np.abs(uv[..., 0] - u)[active].max() > 0.05


def _check_view(name, inp, cam, ph, pw):
    """Scored pixels, attention mask, ranges and scale of an index-coded view against the formulas."""
    fh, fw = FWD[name]
    s, nh, nw, top, left = _resize_layout(name, ph, pw)
    assert inp.image.shape == (fh, fw, 3) and inp.gt.shape == (fh, fw) and inp.scale == s
    assert inp.pad == (top, fh - nh - top, left, fw - nw - left)
    i, j = np.mgrid[0:fh, 0:fw]
    inside = (i >= top) & (i < top + nh) & (j >= left) & (j < left + nw)
    a = _nearest_index(np.clip(i - top, 0, nh - 1), nh, ph)
    b = _nearest_index(np.clip(j - left, 0, nw - 1), nw, pw)
    if name in ("matterport3d", "gv2"):
        src_r, src_c, act = a, b, np.ones((ph, pw), bool)[a, b]
    else:
        row, col, active, _, _ = _sources64(name, cam, ph, pw)
        src_r, src_c, act = np.rint(row[a, b]).astype(int), np.rint(col[a, b]).astype(int), active[a, b]
    expect_scored = inside & act
    ts = PAPER_TEST_SETS[name]
    if ts.crop == "eigen_nyu":
        crop = np.zeros((fh, fw), bool)
        crop[45:471, 41:601] = True
        expect_scored &= crop
    elif ts.crop == "garg":
        crop = np.zeros((fh, fw), bool)
        crop[int(0.40810811 * fh):int(0.99189189 * fh), int(0.03594771 * fw):int(0.96405229 * fw)] = True
        expect_scored &= crop
    assert (inp.mask != expect_scored).sum() <= 2
    both = inp.mask & expect_scored
    r, c = _decode(inp.gt, cam)
    off = (np.abs(r - src_r) + np.abs(c - src_c))[both]
    assert (off > 0).sum() <= max(3, int(2e-4 * both.sum())) and off.max() <= 1
    if ts.attn_mask:
        assert (inp.attn_mask != (inside & act)).sum() <= 2
    else:
        assert inp.attn_mask is None
    if name in ("matterport3d", "gv2"):
        assert inp.lat_range == (float(np.float32(-math.pi / 2)), float(np.float32(math.pi / 2)))
        assert inp.long_range == (float(np.float32(-math.pi)), float(np.float32(math.pi)))
    else:
        assert inp.lat_range == (float(np.float32(-ph / CANO * math.pi / 2)), float(np.float32(ph / CANO * math.pi / 2)))
        assert inp.long_range[1] == float(np.float32(pw / CANO * math.pi / 2))
    return src_r, src_c, inside, act


def _expected_image(name, cam, ph, pw, rgb):
    """Bilinear samples at the formula's positions, 8-bit truncation and OpenCV's linear resize, as configured."""
    fh, fw = FWD[name]
    s, nh, nw, top, left = _resize_layout(name, ph, pw)
    if name in ("matterport3d", "gv2"):
        patch = rgb.astype(np.float32)
    else:
        row, col, active, _, _ = _sources64(name, cam, ph, pw)
        r0, c0 = np.floor(row).astype(int), np.floor(col).astype(int)
        r0, c0 = np.clip(r0, 0, cam.height - 2), np.clip(c0, 0, cam.width - 2)
        fr, fc = (row - r0)[..., None], (col - c0)[..., None]
        x = rgb.astype(np.float64) / 255.0
        patch = ((1 - fr) * (1 - fc) * x[r0, c0] + (1 - fr) * fc * x[r0, c0 + 1] + fr * (1 - fc) * x[r0 + 1, c0]
                 + fr * fc * x[r0 + 1, c0 + 1]) * active[..., None]
        patch = patch.astype(np.float32)
        if PAPER_TEST_SETS[name].quantize == "before":
            patch = (patch * 255.0).astype(np.uint8)
    out = cv2.resize(patch, (nw, nh), interpolation=cv2.INTER_LINEAR)
    pad = PAPER_TEST_SETS[name].pad_rgb
    out = cv2.copyMakeBorder(out, top, fh - nh - top, left, fw - nw - left, cv2.BORDER_CONSTANT, value=list(pad))
    if PAPER_TEST_SETS[name].quantize == "after":
        out = (out * 255.0).astype(np.uint8)
    return out


@pytest.mark.parametrize("name", ["matterport3d", "scannetpp", "kitti360", "nyu", "kitti"])
def test_network_input_and_scored_pixels(name):
    cam = CAMS[name]
    ts = PAPER_TEST_SETS[name]
    ph, pw = (cam.height, cam.width) if ts.patch == "full" else _expected_patch(name, cam)
    s = _coded_sample(name, cam)
    inp = paper_input(s, ts)
    _check_view(name, inp, cam, ph, pw)
    expect = _expected_image(name, cam, ph, pw, s.image)
    diff = np.abs(inp.image.astype(int) - expect.astype(int))
    # The float32 samples are within 0.25 of a level of the float64 ones (grid error < 0.05 px,
    # test above, times the image's slope < 4.8 levels / px), so 8-bit truncation gives at most
    # one level more or less.  Truncated before the resize (ScanNet++), OpenCV's fixed-point
    # linear resize of uint8 turns a one-level change of its input into up to two levels of
    # output (it rounds between its passes: an image and the image + 1 resize to differences
    # of 0, 1 and 2); truncated after it (or not at all), one level.  Which samples flip
    # depends on the CPU's float32 kernels, so only their share is bounded.
    assert diff.max() <= (2 if ts.quantize == "before" else 1) and (diff > 0).mean() < 0.01
    assert inp.image.dtype == np.uint8


def test_ground_truth_conversions_and_caps(tmp_path):
    # NYU / KITTI: z |(u - cx, v - cy, fx)| / fx at the sampled pixel (fx for both axes)
    cam = CAMS["nyu"]
    src_r, src_c = _decode(paper_input(_coded_sample("nyu", cam), PAPER_TEST_SETS["nyu"]).gt, cam)  # the sampling
    z = np.full((480, 640), 2.5, np.float32)
    inp = paper_input(_coded_sample("nyu", cam, kind="z", depth=z), PAPER_TEST_SETS["nyu"])
    fx, _, cx, cy = (np.float32(v) for v in NYU_INTRINSICS)
    expect = 2.5 * np.sqrt((src_c - cx) ** 2 + (src_r - cy) ** 2 + fx ** 2) / fx
    np.testing.assert_allclose(inp.gt[inp.mask], expect[inp.mask], rtol=1e-5)
    assert inp.notes["gt"].startswith("z |(u - cx")
    # caps: 10 m for NYU, so 9.9 m of z far from the centre is out
    far = paper_input(_coded_sample("nyu", cam, kind="z", depth=np.full((480, 640), 9.9, np.float32)),
                      PAPER_TEST_SETS["nyu"])
    assert 0 < far.mask.sum() < inp.mask.sum() and (far.gt[far.mask] < 10).all()
    # ScanNet++: z over the ray table's z (grid_fisheye.npy beside dslr/), else exact rays
    kb = CAMS["scannetpp"].scaled(0.25)  # a smaller image: the patch size depends on cano_sz only
    dslr = tmp_path / "data" / "s" / "dslr"
    (dslr / "resized_images").mkdir(parents=True)
    zs = np.full((kb.height, kb.width), 1.5, np.float32)
    meta = {"image_path": str(dslr / "resized_images" / "DSC00001.JPG")}
    exact = paper_input(_coded_sample("scannetpp", kb, kind="z", depth=zs, meta=meta), PAPER_TEST_SETS["scannetpp"])
    assert "exact" in exact.notes["gt"]
    rays, ok = kb.rays()
    ratio = exact.gt[exact.mask] / 1.5
    assert ratio.min() >= 1.0 - 1e-6 and ratio.max() <= 1 / np.asarray(rays)[..., 2][ok].min() + 1e-4
    table = np.zeros((kb.height // 2, kb.width // 2, 4), np.float32)
    table[..., 2] = 0.5
    np.save(dslr / "grid_fisheye.npy", table)
    tab = paper_input(_coded_sample("scannetpp", kb, kind="z", depth=zs, meta=meta), PAPER_TEST_SETS["scannetpp"])
    np.testing.assert_allclose(tab.gt[tab.mask], 3.0, rtol=1e-6)
    assert "grid_fisheye.npy" in tab.notes["gt"]


def test_crops_on_the_network_input_and_the_swin_kitti_config():
    cam = CAMS["kitti"]
    s = _coded_sample("kitti", cam)
    garg = paper_input(s, PAPER_TEST_SETS["kitti"])
    rows = np.flatnonzero(garg.mask.any(1))
    assert rows.min() >= int(0.40810811 * 300) and rows.max() < int(0.99189189 * 300)
    cols = np.flatnonzero(garg.mask.any(0))
    assert cols.min() >= int(0.03594771 * 1000) and cols.max() < int(0.96405229 * 1000)
    none = paper_input(s, PAPER_TEST_SETS["kitti"], crop=None)
    assert none.mask.sum() > garg.mask.sum() and np.array_equal(none.mask, none.attn_mask)
    # the Swin-L outdoor KITTI config has crop "": evaluate_paper picks it from the model's backbone
    swin = _StubNet(backbone="swin_large_22k")
    rep = evaluate_paper(swin, [s], dataset_name="kitti")
    assert rep.settings["crop"] is None and rep.counts["n_pixels"] == none.mask.sum()
    r101 = evaluate_paper(_StubNet(backbone="resnet101"), [s], dataset_name="kitti")
    assert r101.settings["crop"] == "garg" and r101.counts["n_pixels"] == garg.mask.sum()
    # NYU: the Eigen crop [45:471, 41:601] of the 480 x 640 network input
    nyu = paper_input(_coded_sample("nyu", CAMS["nyu"]), PAPER_TEST_SETS["nyu"])
    outside = np.ones((480, 640), bool)
    outside[45:471, 41:601] = False
    assert not nyu.mask[outside].any() and nyu.attn_mask[outside].any()


def test_kitti360_ego_mask(tmp_path):
    cam = CAMS["kitti360"]
    s = _coded_sample("kitti360", cam, meta={"camera_name": "image_03"})
    plain = paper_input(s, PAPER_TEST_SETS["kitti360"])
    ego = np.zeros((1400, 1400), bool)
    ego[1100:] = True  # the car's bonnet at the bottom of the fisheye image
    masked = paper_input(s, PAPER_TEST_SETS["kitti360"], ego_mask=ego)
    r, _ = _decode(plain.gt, cam)
    lost = plain.mask & ~masked.mask
    assert lost.sum() > 0 and (r[lost] >= 1099).all() and not (masked.mask & (r >= 1101)).any()
    assert not masked.attn_mask[lost].any() and masked.notes["ego_mask"]
    # found where the DAC repository keeps them (splits/kitti360/ beside datasets/kitti360/)
    root = tmp_path / "datasets" / "kitti360"
    root.mkdir(parents=True)
    (tmp_path / "splits" / "kitti360").mkdir(parents=True)
    np.save(tmp_path / "splits" / "kitti360" / "mask_right_fisheye.npy", ego)
    found = find_ego_masks(root)
    assert list(found) == ["image_03"] and np.array_equal(found["image_03"], ego)
    rep = evaluate_paper(_StubNet(), _Seq([s], root), dataset_name="kitti360")
    assert rep.settings["ego_mask"] == ["image_03"] and rep.counts["n_pixels"] == masked.mask.sum()


# ------------------------------------------------------------------ the runner
class _StubNet(torch.nn.Module):
    """A network with DAC's call contract returning given constants (one per call, the last repeats)."""

    def __init__(self, values=(1.0,), backbone="resnet101"):
        super().__init__()
        self.values = list(values)
        self.calls = []
        self.config = types.SimpleNamespace(name="stub", backbone=backbone, image_mean=(0.485, 0.456, 0.406),
                                            image_std=(0.229, 0.224, 0.225))

    def forward(self, image, *, lat_range=None, long_range=None, mask=None, fill_masked=True):
        self.calls.append({"image": image, "lat_range": lat_range, "long_range": long_range, "mask": mask,
                           "fill_masked": fill_masked})
        v = self.values[min(len(self.calls) - 1, len(self.values) - 1)]
        return {"depth": torch.full((image.shape[0], 1, *image.shape[-2:]), float(v))}


class _Seq(list):
    def __init__(self, items, root=None):
        super().__init__(items)
        self.root = root


def test_runner_metrics_closed_form_and_aggregation():
    cam = CAMS["matterport3d"]
    scale = min(512 / 1400, 1024 / 2800)
    d_a = np.full((512, 1024), 2.0, np.float32)
    d_b = d_a.copy()
    d_b[:256] = 0  # half as many scored pixels
    views = [_coded_sample("matterport3d", cam, depth=d_a), _coded_sample("matterport3d", cam, depth=d_b)]
    net = _StubNet(values=(2.2 / scale, 3.0 / scale))
    rep = evaluate_paper(net, views, dataset_name="matterport3d")
    # batch 1: every metric is the mean over the two images
    assert rep.metrics["abs_rel"] == pytest.approx((0.1 + 0.5) / 2, rel=1e-6)
    assert rep.metrics["d1"] == pytest.approx(0.5)  # 1.1 inside 1.25, 1.5 not
    assert rep.metrics["log10"] == pytest.approx((math.log10(1.1) + math.log10(1.5)) / 2, rel=1e-6)
    assert rep.metrics["rmse"] == pytest.approx((math.sqrt(0.04 + 1e-6) + math.sqrt(1.0 + 1e-6)) / 2, rel=1e-6)
    assert rep.settings["protocol"] == "dac" and rep.settings["aggregation"] == 1
    assert rep.settings["fwd_size"] == [512, 1024] and rep.counts["n_images"] == 2
    # pooled over all pixels instead: weighted 2:1
    net2 = _StubNet(values=(2.2 / scale, 3.0 / scale))
    pooled = evaluate_paper(net2, views, dataset_name="matterport3d", aggregation="pixels")
    assert pooled.metrics["abs_rel"] == pytest.approx((2 * 0.1 + 0.5) / 3, rel=1e-6)
    # what the network got: the loader's image, the patch's lat / lon ranges, no attention mask for Pano3D
    call = net.calls[0]
    assert call["mask"] is None and tuple(call["image"].shape) == (1, 3, 512, 1024)
    assert call["lat_range"].tolist() == [[pytest.approx(-math.pi / 2), pytest.approx(math.pi / 2)]]


def test_config_scales_with_the_models_canonical_height():
    # a model with a 700-row canonical ERP sees every view at the released models' relative resolution
    net = _StubNet(values=(2.0,))
    net.config.erp_height = 700
    rep = evaluate_paper(net, [_coded_sample("nyu", CAMS["nyu"])], dataset_name="nyu")
    assert rep.settings["cano_size"] == [700, 700] and rep.settings["fwd_size"] == [240, 320]
    assert tuple(net.calls[0]["image"].shape) == (1, 3, 240, 320)
    pw = int(700 * (1.105 + 0.314) / math.pi)
    ph = int(pw * 240 / 320)
    assert (ph, pw) == (237, 316)
    lat = net.calls[0]["lat_range"][0].tolist()
    assert lat[1] == pytest.approx(ph / 700 * math.pi / 2, rel=1e-6)
    mask = net.calls[0]["mask"][0, 0].numpy()
    assert mask.shape == (240, 320)
    # the Eigen crop as the same fractions of the 240 x 320 input
    assert rep.counts["n_gt_pixels"] <= (int(471 / 2) - int(45 / 2)) * (int(601 / 2) - int(41 / 2))


def test_run_network_passes_the_attention_mask_without_filling():
    cam = CAMS["nyu"]
    inp = paper_input(_coded_sample("nyu", cam), PAPER_TEST_SETS["nyu"])
    net = _StubNet(values=(3.0,))
    pred = run_network(net, inp)
    call = net.calls[0]
    assert call["fill_masked"] is False and torch.equal(call["mask"][0, 0], torch.from_numpy(inp.attn_mask))
    np.testing.assert_allclose(pred, 3.0 * inp.scale)
    x = call["image"][0].permute(1, 2, 0).numpy() * np.array([0.229, 0.224, 0.225]) + np.array([0.485, 0.456, 0.406])
    np.testing.assert_allclose(x * 255, inp.image, atol=1e-3)


def test_unsupported_cameras_and_sets():
    cam = camgeo.Division(width=64, height=48, fx=50, fy=50, cx=31.5, cy=23.5, k=-0.1)
    with pytest.raises(ValueError, match="protocol camgeo"):
        paper_input(_coded_sample("scannetpp", cam), PAPER_TEST_SETS["scannetpp"])
    with pytest.raises(ValueError, match="protocol camgeo"):
        evaluate_paper(_StubNet(), [_coded_sample("nyu", CAMS["nyu"])], dataset_name="hm3d")
    with pytest.raises(ValueError, match="2:1 equirectangular"):
        paper_input(_coded_sample("nyu", CAMS["nyu"]), PAPER_TEST_SETS["matterport3d"])


# ------------------------------------------------------------------ the command
def _nyu_fixture(root: Path, n=2):
    from dac_models.data.io import write_png16, write_rgb

    rng = np.random.default_rng(0)
    for k in range(n):
        write_rgb(root / "bathroom" / f"rgb_0000{k}.jpg", rng.integers(0, 255, (480, 640, 3), dtype=np.uint8))
        write_png16(root / "bathroom" / f"sync_depth_0000{k}.png", np.full((480, 640), 2500 + 100 * k, np.uint16))


@pytest.fixture(scope="module")
def tiny_checkpoint(tmp_path_factory):
    import dac_models
    from dac_models.weights.checkpoint import save_model

    torch.manual_seed(0)
    d = tmp_path_factory.mktemp("ckpt")
    return save_model(dac_models.create_model("dac_tiny").eval(), d / "tiny.safetensors")


def test_cli_dac_protocol_end_to_end(tmp_path, tiny_checkpoint, capsys):
    _nyu_fixture(tmp_path / "nyu")
    out = tmp_path / "res"
    rc = main(["--weights", str(tiny_checkpoint), "--dataset", f"nyu={tmp_path / 'nyu'}", "--out", str(out)])
    assert rc == 0, capsys.readouterr().err
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert doc["protocols"] == ["dac"] and doc["metrics"] == ["d1", "d2", "d3", "abs_rel", "rmse", "log10"]
    row = doc["table"][0]["nyu"]
    assert set(row) == {"d1", "d2", "d3", "abs_rel", "rmse", "log10"} and all(v is not None for v in row.values())
    rep = doc["reports"][0]
    assert rep["settings"]["protocol"] == "dac" and rep["counts"]["n_images"] == 2
    assert rep["settings"]["crop"] == "eigen_nyu"
    assert rep["settings"]["model"]["kind"] == "checkpoint"
    # dac_tiny's canonical ERP is 140 rows, not 1400: the released config scaled by 1/10 (NYU 48 x 64)
    assert rep["settings"]["cano_size"] == [140, 140] and rep["settings"]["fwd_size"] == [48, 64]
    assert rep["settings"]["cano_from"].startswith("model erp_height")
    assert "protocol=dac" in (out / "results.md").read_text(encoding="utf-8")
    # the same model with our protocol: image-space scoring, the paper's resolution rule
    rc = main(["--protocol", "camgeo", "--weights", str(tiny_checkpoint), "--dataset", f"nyu={tmp_path / 'nyu'}",
               "--out", str(tmp_path / "ours")])
    assert rc == 0
    rep = json.loads((tmp_path / "ours" / "results.json").read_text(encoding="utf-8"))["reports"][0]
    assert rep["settings"]["protocol"] == "camgeo" and rep["settings"]["resolution"] == "paper"
    assert rep["settings"]["space"] == "image"


def test_cli_protocol_choice_and_errors(tmp_path, tiny_checkpoint, capsys):
    _nyu_fixture(tmp_path / "nyu", n=1)
    assert main(["--protocol", "dac", "--predictor", "oracle", "--dataset", f"nyu={tmp_path / 'nyu'}"]) == 2
    assert "--weights" in capsys.readouterr().err
    assert main(["--weights", str(tiny_checkpoint), "--predictor", "oracle",
                 "--dataset", f"nyu={tmp_path / 'nyu'}"]) == 2
    assert "not both" in capsys.readouterr().err
    assert main(["--protocol", "dac", "--weights", str(tiny_checkpoint), "--dataset", f"synthetic={tmp_path}"]) == 2
    assert "paper's test sets" in capsys.readouterr().err
    assert main(["--weights", str(tmp_path / "nope"), "--dataset", f"nyu={tmp_path / 'nyu'}"]) == 2
    assert "nope" in capsys.readouterr().err
    # --predictor keeps our protocol by default, even on a paper test set
    assert main(["--predictor", "oracle", "--dataset", f"nyu={tmp_path / 'nyu'}", "--out", str(tmp_path / "o")]) == 0
    assert "[camgeo]" in capsys.readouterr().out
