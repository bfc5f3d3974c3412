"""Every field of every cache key has a test that fails without it (issue 28, item 7).

A mutation run of the suite dropped ``roll`` from the predictor's plan-cache key and left the
invalid entries of the Torch ``grid_sample`` coordinates at 0 instead of the far sentinel, and
the suite still passed.  Here each field of each key is changed alone and the cached answer must
equal a fresh one (so a dropped field returns a stale entry and fails):

* the predictor's plans: ``(camera, view (pitch, roll), mask, device, sampler, resample,
  resolution, min_patch)`` -- the key's length is checked against that list, so a new field needs
  a case here;
* ``WarpMaps.key``: ``(camera, target, R, interpolation, border)``;
* the Torch grids a ``Warper`` / batch ``Warper`` / ``WarpMaps`` keeps per ``(device, dtype)``,
  and the rays ``camgeo.depth`` keeps per ``(camera, dtype)``;
* the remap-ready coordinates: invalid entries at ``_FAR`` in the Torch grids exactly as in the
  NumPy maps (``grid_sample`` reads nothing there, whatever masks the output afterwards).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import torch.nn.functional as F  # noqa: E402
from conftest import requires_cuda  # noqa: E402

import camgeo  # noqa: E402
import dac_models  # noqa: E402
from camgeo.maps import WarpMaps  # noqa: E402
from camgeo.warping import _batchwarp, core  # noqa: E402
from camgeo.warping._warpmap import _FAR, _sampling_uv  # noqa: E402
from dac_models.data.render import render_view  # noqa: E402
from dac_models.infer import DepthAnyCamera  # noqa: E402

EXAMPLES = Path(camgeo.__file__).resolve().parent / "examples"
KB = camgeo.load_camera(EXAMPLES / "kb_fisheye_200.json")
CAM = KB.scaled(64 / KB.width)
FIELDS = ("range", "valid", "z_valid", "erp_range", "erp_valid")


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    return dac_models.create_model("dac_tiny").eval()


@pytest.fixture(scope="module")
def frame():
    return render_view(CAM, seed=3).image


def _same(a, b, what):
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f"{what}: {f}")


def _fresh(net, **kw):
    return DepthAnyCamera(net, device="cpu", plan_cache_size=0, **kw)


# ----------------------------------------------------------- the plan cache
def test_roll_is_part_of_the_plan_key(net, frame):
    """The mutation the suite missed: a frame at roll 0, then at roll 0.2, builds two plans, each equal
    to a fresh predictor's result; roll 0 again is the first plan."""
    dac = DepthAnyCamera(net, device="cpu")
    level = dac.predict(frame, CAM, roll=0.0)
    rolled = dac.predict(frame, CAM, roll=0.2)
    assert dac.plans.builds == 2 and rolled.roll == 0.2
    _same(level, _fresh(net).predict(frame, CAM, roll=0.0), "roll 0")
    _same(rolled, _fresh(net).predict(frame, CAM, roll=0.2), "roll 0.2")
    assert not np.array_equal(level.erp_valid, rolled.erp_valid) or not np.array_equal(level.range, rolled.range)
    assert dac.plan(CAM, 0.0, 0.0).roll == 0.0 and dac.plans.builds == 2 and dac.plans.hits >= 1


def test_every_field_of_the_plan_key(net, frame):
    """One predictor, one field changed at a time (the call's arguments, or the predictor's attributes):
    a new plan each time, and the result a fresh predictor with those settings gives."""
    dac = DepthAnyCamera(net, device="cpu", sampler="cv2")
    mask = np.zeros((CAM.height, CAM.width), bool)
    mask[8:56, 8:56] = True
    settings = {"sampler": "cv2", "resample": "bilinear", "resolution": "train", "min_patch": dac.min_patch}
    call = {"camera": CAM, "pitch": 0.0, "roll": 0.0, "mask": None}
    steps = [  # (key field, what changes)
        ("camera", {"camera": CAM.replace(cx=CAM.cx + 2.0)}),
        ("view: pitch", {"pitch": 0.15}),
        ("view: roll", {"roll": -0.1}),
        ("mask", {"mask": mask}),
        ("sampler", {"sampler": "torch"}),
        ("resample", {"resample": "nearest"}),
        ("resolution", {"resolution": 0.5}),
        ("min_patch", {"min_patch": 4}),
    ]
    dac.predict(frame, CAM)
    for i, (field, change) in enumerate(steps, start=2):
        for k, v in change.items():
            if k in settings:
                settings[k] = v
                setattr(dac, k, v)
            else:
                call[k] = v
        got = dac.predict(frame, call["camera"], pitch=call["pitch"], roll=call["roll"], mask=call["mask"])
        assert dac.plans.builds == i, f"{field}: no new plan"
        want = _fresh(net, **settings).predict(frame, call["camera"], pitch=call["pitch"], roll=call["roll"],
                                               mask=call["mask"])
        _same(got, want, field)
    dac.min_patch = 10_000  # a stale plan would not notice that the patch is now too small
    with pytest.raises(ValueError, match="too narrow"):
        dac.predict(frame, call["camera"], pitch=call["pitch"], roll=call["roll"], mask=call["mask"])
    key = next(iter(dac.plans.keys()))
    # camera, view, mask, device, sampler, resample, resolution, min_patch: all but the device changed above
    # (the device is the model's, fixed per predictor: test_plan_key_device)
    assert len(key) == 8, f"a new plan-key field needs a case here: {key}"
    assert key[3] == str(dac.device)


@requires_cuda
def test_plan_key_device(net, frame):
    cpu = DepthAnyCamera(net, device="cpu", sampler="torch").plan(CAM)
    gpu = DepthAnyCamera(net, device="cuda", sampler="torch")
    plan = gpu.plan(CAM)
    assert plan.device.type == "cuda" and next(iter(gpu.plans.keys()))[3] == str(gpu.device)
    np.testing.assert_array_equal(plan.erp_valid, cpu.erp_valid)


# --------------------------------------------------------------- warp maps
def test_every_field_of_the_warp_maps_key():
    """WarpMaps.key names every constructor argument: changing one changes the key, and maps with equal
    keys give identical outputs (``border`` was missing: two borders shared one key)."""
    patch = camgeo.patch_for_camera(CAM, erp_height=64, pitch=0.1)
    R = camgeo.rotation_from_pitch_roll(0.1, 0.0)
    base = dict(camera=CAM, target=patch, R=R, interpolation="bilinear", border=0)
    changes = {"camera": CAM.replace(cx=CAM.cx + 1.0), "target": patch.replace(cx=patch.cx + 1.0),
               "R": camgeo.rotation_from_pitch_roll(0.12, 0.0), "interpolation": "nearest", "border": 9.0}
    assert set(changes) == set(base)
    img = np.random.default_rng(0).random((CAM.height, CAM.width, 3)).astype(np.float32)
    ref, _ = WarpMaps(**base).to_target(img)
    assert WarpMaps.key(**base) == WarpMaps.key(**{**base, "camera": CAM.scaled(1.0), "R": R.copy(), "border": 0.0})
    for name, value in changes.items():
        kw = {**base, name: value}
        assert WarpMaps.key(**kw) != WarpMaps.key(**base), name
        if name != "target":
            out, _ = WarpMaps(**kw).to_target(img)
            assert not np.array_equal(out, ref), f"{name} changes nothing: the key need not hold it"


def test_torch_grid_caches_are_keyed_by_dtype():
    """One Warper (and a batch Warper, and WarpMaps' depth map) used with uint8, then float64, then float32
    tensors: each result has the input's dtype and equals a fresh object's (a float32 grid reused for
    float64 images rounds the coordinates differently).  The batch Warper keeps float32 maps per device
    and casts them per call: its key is the device alone."""
    dst = CAM.replace(fx=CAM.fx * 0.8, fy=CAM.fy * 0.8)
    img = torch.from_numpy(np.random.default_rng(1).random((3, CAM.height, CAM.width)))
    w = camgeo.Warper(CAM, dst)
    wb = camgeo.Warper([CAM, CAM], [dst, dst])
    for x in ((img * 255).to(torch.uint8), img, img.float()):
        for warper, fresh, inp in ((w, camgeo.Warper(CAM, dst), x), (wb, camgeo.Warper([CAM, CAM], [dst, dst]),
                                                                        torch.stack([x, x]))):
            out, ok = warper(inp)
            want, ok_want = fresh(inp)
            assert out.dtype == inp.dtype
            assert torch.equal(out, want) and torch.equal(ok, ok_want)
    maps = WarpMaps(CAM, dst)
    rng = torch.from_numpy(np.random.default_rng(2).uniform(1, 5, (dst.height, dst.width)))
    for r in (rng.float(), rng):
        out, ok = maps.depth_to_camera(r, mode="valid_bilinear")
        want, ok_want = WarpMaps(CAM, dst).depth_to_camera(r, mode="valid_bilinear")
        assert out.dtype == r.dtype and torch.equal(out, want) and torch.equal(ok, ok_want)


def test_depth_rays_cache_is_keyed_by_camera_and_dtype():
    from camgeo import depth

    other = CAM.replace(cx=CAM.cx + 3.0)
    z = np.random.default_rng(3).uniform(1, 4, (CAM.height, CAM.width))
    for cam in (CAM, other):
        for dt in (np.float32, np.float64):
            got, ok = camgeo.z_to_range(z.astype(dt), cam)
            depth._RAYS.clear()
            want, ok_want = camgeo.z_to_range(z.astype(dt), cam)
            assert got.dtype == dt and np.array_equal(got, want) and np.array_equal(ok, ok_want), (cam, dt)
    depth._RAYS.clear()
    a, _ = camgeo.z_to_range(z.astype(np.float32), CAM)
    b, _ = camgeo.z_to_range(z.astype(np.float32), other)
    assert not np.array_equal(a, b)


# ------------------------------------------------- the far sentinel in grids
def _far_grid(grid, valid, w, h, some_invalid=True):
    """Invalid entries of a ``grid_sample`` grid are ``_FAR`` pixels (``(2 FAR + 1) / size - 1``) and read
    nothing: a grid_sample of ones there gives exactly 0."""
    g = grid.reshape(-1, *grid.shape[-3:])
    v = valid.reshape(-1, *valid.shape[-2:]).expand(g.shape[0], -1, -1)
    assert v.any() and (~v).any() >= some_invalid
    far = torch.tensor([(2.0 * _FAR + 1.0) / w - 1.0, (2.0 * _FAR + 1.0) / h - 1.0], dtype=g.dtype)
    assert torch.equal(g[~v], far.expand(int((~v).sum()), 2))
    ones = torch.ones(g.shape[0], 1, h, w, dtype=g.dtype)
    read = F.grid_sample(ones, g, mode="bilinear", padding_mode="zeros", align_corners=False)[:, 0]
    assert (read[~v] == 0).all()
    assert (read[v] > 1 - 1e-5).all()  # (valid entries: clamped to the outer pixel centres, up to rounding)


def test_torch_grids_send_invalid_entries_far(monkeypatch):
    """warp's Torch path, the batch warp, Warper's device grid and the predictor's torch-sampler plan: the
    coordinates grid_sample receives are the far sentinel where the map is invalid, as in the NumPy maps."""
    patch = camgeo.patch_for_camera(CAM, erp_height=96, pitch=0.2)
    R = camgeo.rotation_from_pitch_roll(0.2, 0.0)
    seen = []

    def spy(image, grid, valid, interpolation, border):
        seen.append((grid, valid))
        return real(image, grid, valid, interpolation, border)

    real = core._grid_sample
    monkeypatch.setattr(core, "_grid_sample", spy)
    monkeypatch.setattr(_batchwarp, "_grid_sample", spy)
    img = torch.rand(3, CAM.height, CAM.width, dtype=torch.float64)
    camgeo.warp(img, CAM, patch, R=R)  # the exact map (float64)
    camgeo.warp(img.float(), CAM, patch, R=R)  # the fused float32 map of an ERP patch
    camgeo.warp(torch.stack([img, img]), [CAM, CAM], [patch, patch], R=np.stack([R, R]))
    w = camgeo.Warper(CAM, patch, R=R)
    w(img.float())
    assert len(seen) == 4
    for grid, valid in seen:
        _far_grid(grid, valid, CAM.width, CAM.height)
    # the NumPy maps, pinned the same way
    us, vs, ok = core._compute_map(CAM, patch, R, np.zeros((), np.float64))
    u, v = _sampling_uv(us, vs, ok, CAM.width - 1, CAM.height - 1)
    assert (u[~ok] == _FAR).all() and (v[~ok] == _FAR).all() and (w._u[~w.valid] == _FAR).all()
    ut, vt = _sampling_uv(torch.from_numpy(us), torch.from_numpy(vs), torch.from_numpy(ok), CAM.width - 1,
                          CAM.height - 1)
    assert (ut[~torch.from_numpy(ok)] == _FAR).all() and (vt[~torch.from_numpy(ok)] == _FAR).all()


def test_predictor_torch_plan_grids_are_far(net):
    plan = DepthAnyCamera(net, device="cpu", sampler="torch").plan(CAM, 0.1, 0.05)
    for warper, src, some_invalid in ((plan.forward, plan.camera, True), (plan.back, plan.patch, False)):
        grid, valid = warper._grid(torch.zeros((), dtype=torch.float32))
        _far_grid(grid, valid, src.width, src.height, some_invalid)


def test_inverse_tables_are_keyed_by_coefficients_and_range():
    """The radial inverse tables shared by cameras (``cameras._common._INVERSES``, keyed by the
    coefficients and the range): two Mei cameras with one radial polynomial but other ``xi`` tabulate
    other ranges, and each unprojects as it does with the cache cleared."""
    from camgeo.cameras._common import _INVERSES

    a = camgeo.Mei(width=640, height=480, fx=300.0, fy=300.0, cx=319.5, cy=239.5, xi=1.5, k1=-0.05, k2=0.01)
    b = a.replace(xi=2.5)
    uv = a.pixel_grid()[::40, ::40].reshape(-1, 2)
    for first, second in ((a, b), (b, a)):
        _INVERSES.clear()
        first.unproject(uv)
        got, ok = second.unproject(uv)
        _INVERSES.clear()
        want, ok_want = second.unproject(uv)
        assert np.array_equal(ok, ok_want) and np.array_equal(got, want)
