"""camgeo.calibrate / compare_models: round trips for every model, bad inputs, observability, outliers.

The views are synthetic: board corners projected by a true camera at random poses (camgeo/calib/_calib_synth),
so the truth is known; recovery is measured by the dense-ray error (the true camera's pixels against the
estimate's projections of their rays, over the cone of incidence the corners covered).
"""

from __future__ import annotations

import math
import warnings
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import camgeo
from camgeo.calib import CalibrationWarning, EstimationError
from camgeo.calib._calib_init import so3_exp
from camgeo.calib._calib_jac import project_jacobian
from camgeo.calib._calib_synth import dense_error, grid_points, max_incidence, synthetic_views
from camgeo.calib.calibrate import MODEL_ALIASES, calibrate, compare_models

BOARD = grid_points(6, 7, 0.04)
W, H = 640, 480
# the built-in lens models (a plugin's model, e.g. the example plugin's equisolid, has no test camera
# here: its contract is camgeo.testing's, run by its own package)
MODELS = [m for m in camgeo.list_camera_models()
          if m != "equirectangular" and camgeo.model_class(m).__module__.startswith("camgeo.")]


def _mid(lo, hi):
    """The deterministic draw: the middle of the range."""
    return 0.5 * (lo + hi)


def _true_camera(u, model):
    """A plausible camera of ``model`` (640x480), its values drawn by ``u(lo, hi)``, and the largest
    board angle (degrees) it sees well."""
    c = {"cx": (W - 1) / 2 + u(-12, 12), "cy": (H - 1) / 2 + u(-12, 12)}

    def focal(f0):
        return {"fx": f0, "fy": f0 * u(0.995, 1.005)}

    wide = 200.0 * u(0.85, 1.15)
    if model == "pinhole":
        return camgeo.Pinhole(width=W, height=H, **focal(u(300, 450)), **c), 25
    if model == "opencv":
        return camgeo.OpenCV(width=W, height=H, **focal(u(300, 450)), **c, k1=u(-0.25, 0.05),
                             k2=u(-0.02, 0.05), p1=u(-1e-3, 1e-3), p2=u(-1e-3, 1e-3),
                             k3=u(-0.01, 0.01)), 25
    if model == "division":
        return camgeo.model_class(model)(width=W, height=H, **focal(u(300, 450)), **c,
                                         k=u(-0.3, 0.0)), 30
    if model == "kannala_brandt":
        return camgeo.KannalaBrandt(width=W, height=H, **focal(wide), **c, k1=u(-0.02, 0.05),
                                    k2=u(-0.01, 0.01), k3=u(-2e-3, 2e-3), k4=u(-4e-4, 4e-4)), 85
    if model == "double_sphere":
        xi = u(-0.3, 0.3)
        return camgeo.model_class(model)(width=W, height=H, **focal(wide * (1 + xi)), **c, xi=xi,
                                         alpha=u(0.5, 0.7)), 85
    if model in ("unified", "extended_unified"):
        extra = {"beta": u(0.8, 1.2)} if model == "extended_unified" else {}
        return camgeo.model_class(model)(width=W, height=H, **focal(wide), **c, alpha=u(0.5, 0.7),
                                         **extra), 85
    if model == "mei":
        xi = u(0.8, 1.4)
        return camgeo.model_class(model)(width=W, height=H, **focal(wide * (1 + xi)), **c, xi=xi,
                                         k1=u(-0.1, 0.05), k2=u(-0.01, 0.01),
                                         p1=u(-5e-4, 5e-4), p2=u(-5e-4, 5e-4)), 75
    if model == "field_of_view":
        w = u(0.6, 1.1)
        return camgeo.model_class(model)(width=W, height=H, **focal(wide * w / (2 * math.tan(w / 2))), **c, w=w), 80
    small = {"p": lambda: u(-3e-4, 3e-4)}
    if model == "fisheye624":
        ks = {f"k{i}": u(-0.01, 0.01) / (i + 1) ** 2 for i in range(6)}
        extra = {n: small["p"]() for n in ("p0", "p1", "s0", "s1", "s2", "s3")}
        return camgeo.model_class(model)(width=W, height=H, **focal(wide), **c, **ks, **extra), 85
    if model == "thin_prism_fisheye":
        return camgeo.model_class(model)(width=W, height=H, **focal(wide), **c, k1=u(-0.02, 0.05),
                                         k2=u(-0.005, 0.005), k3=u(-1e-3, 1e-3), k4=0.0,
                                         p1=small["p"](), p2=small["p"](), sx1=small["p"](), sy1=small["p"]()), 85
    raise AssertionError(f"no test camera for {model}")


@st.composite
def scenes(draw, model):
    cam, max_deg = _true_camera(lambda lo, hi: draw(st.floats(lo, hi, allow_nan=False)), model)
    seed = draw(st.integers(0, 2 ** 31 - 1))
    views, poses = synthetic_views(cam, BOARD, 8, max_angle=math.radians(max_deg), rng=np.random.default_rng(seed),
                                   span=math.radians(60 if max_deg > 40 else 45))
    return cam, views, poses


def test_every_registered_lens_model_has_a_test_camera():
    assert "kannala_brandt" in MODELS and "equirectangular" not in MODELS and len(MODELS) >= 11
    for m in MODELS:
        assert _true_camera(_mid, m)[0].model == m


@pytest.mark.parametrize("model", MODELS)
@settings(max_examples=2, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=st.data())
def test_round_trip_noise_free(model, data):
    """Noise-free corners, intrinsics and poses unknown: the estimate reproduces the true camera's rays.

    Mei's (xi, k1, k2) have shallow local minima (measured: rms up to 4e-3 px, rays within 0.05 px of the
    truth, from starts on the wrong side of the true xi) that the joint solve may end in; every other model
    ends at the truth."""
    cam, views, poses = data.draw(scenes(model))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", CalibrationWarning)
        res = calibrate(views, model=model, image_size=cam.size, outlier_sigma=None)
    assert res.camera.model == model
    rms_tol, dense_tol = (1e-2, 0.1) if model == "mei" else (1e-3, 2e-3)
    assert res.rms < rms_tol
    assert dense_error(cam, res.camera, max_incidence(views, poses)) < dense_tol
    R, t = res.poses[1]
    tol = 1e-4 if model != "mei" else 1e-2
    assert np.allclose(R, poses[1][0], atol=tol) and np.allclose(t, poses[1][1], atol=tol / 10)


@pytest.mark.parametrize("model,max_deg", [("kannala_brandt", 95), ("double_sphere", 95), ("opencv", 30)])
def test_small_noise_recovers_and_reports_honest_statistics(model, max_deg):
    """0.3 px noise: the rms is the noise's (sqrt(2) sigma for the norm), the std covers the error."""
    rng = np.random.default_rng(7)
    cam, _ = _true_camera(_mid, model)
    views, poses = synthetic_views(cam, grid_points(8, 9, 0.04), 16, max_angle=math.radians(max_deg), noise=0.3,
                                   rng=rng, span=math.radians(70))
    res = calibrate(views, model=model, image_size=cam.size)
    assert abs(res.rms / (0.3 * math.sqrt(2)) - 1) < 0.1
    assert abs(res.sigma / 0.3 - 1) < 0.1
    for name in ("fx", "fy", "cx", "cy"):  # within 4 std of the truth
        assert abs(res.camera.params[name] - cam.params[name]) < 4 * res.std[name], name
    assert dense_error(cam, res.camera, max_incidence(views, poses)) < 0.5


def test_fisheye_boards_past_90_degrees_from_the_default_start():
    """A 200-degree KB lens with boards up to 100 degrees off-axis: no init, no OpenCV."""
    cam = camgeo.KannalaBrandt(width=800, height=800, fx=230, fy=230.5, cx=402, cy=397, k1=0.02, k2=-0.01,
                               k3=0.003, k4=-0.0005)
    views, poses = synthetic_views(cam, grid_points(7, 8, 0.03), 12, max_angle=math.radians(100),
                                   rng=np.random.default_rng(3), span=math.radians(60))
    assert math.degrees(max_incidence(views, poses)) > 95
    res = calibrate(views, image_size=cam.size)
    assert dense_error(cam, res.camera, max_incidence(views, poses)) < 1e-3


def _jac_fd(cam, pts):
    """Central differences of project() w.r.t. every parameter and the point (the reference)."""
    cls, p = type(cam), dict(cam.params)
    J = np.zeros((len(pts), 2, len(p)))
    for j, n in enumerate(p):
        h = 1e-6 * max(abs(p[n]), 1e-2)
        up = cls(width=cam.width, height=cam.height, **{**p, n: p[n] + h}).project(pts)[0]
        dn = cls(width=cam.width, height=cam.height, **{**p, n: p[n] - h}).project(pts)[0]
        J[:, :, j] = (up - dn) / (2 * h)
    return J


@pytest.mark.parametrize("model", MODELS)
def test_autograd_and_numeric_jacobians_agree(model):
    pytest.importorskip("torch")
    cam, _ = _true_camera(_mid, model)
    rng = np.random.default_rng(1)
    d = rng.normal(size=(40, 3)) * [0.4, 0.4, 0.0] + [0, 0, 1.0]
    free = list(cam.param_names)
    got = {m: project_jacobian(type(cam), cam.size, dict(cam.params), free, d, m) for m in ("autograd", "numeric")}
    ok = got["autograd"][1]
    assert ok.all()
    ref = _jac_fd(cam, d)
    for m, (_, _, Jp, _) in got.items():
        assert np.allclose(Jp, ref, rtol=1e-5, atol=1e-5 * np.abs(ref).max()), m
    assert np.allclose(got["autograd"][3], got["numeric"][3], rtol=1e-5, atol=1e-6)


def test_numeric_jacobian_gives_the_same_calibration():
    pytest.importorskip("torch")
    cam = _true_camera(_mid, "double_sphere")[0].replace(xi=0.2, fx=240.0, fy=240.0)
    views, _ = synthetic_views(cam, BOARD, 8, max_angle=math.radians(80), noise=0.2, rng=np.random.default_rng(2))
    a = calibrate(views, model="ds", image_size=cam.size, jacobian="numeric")
    b = calibrate(views, model="ds", image_size=cam.size, jacobian="autograd")
    for n in cam.param_names:
        assert a.camera.params[n] == pytest.approx(b.camera.params[n], rel=1e-6, abs=1e-8)
    assert a.rms == pytest.approx(b.rms, rel=1e-9)


# ------------------------------------------------------------------------------- parameters held
def test_fix_holds_parameters_at_init_or_default_and_free_releases_defaults():
    cam, _ = _true_camera(_mid, "opencv")
    views, _ = synthetic_views(cam, BOARD, 8, max_angle=math.radians(25), rng=np.random.default_rng(4),
                               span=math.radians(45))
    res = calibrate(views, model="opencv", image_size=cam.size, fix=("k3",))
    assert res.camera.k3 == 0.0 and "k3" not in res.free and res.fixed["k3"] == 0.0
    assert res.camera.k4 == 0.0 and "k4" in res.fixed  # held by default (cv2.calibrateCamera's flags)
    assert "k1" in res.std and "k3" not in res.std
    freed = calibrate(views, model="opencv", image_size=cam.size, free=("k4",), fix="k3")
    assert "k4" in freed.free and "k5" not in freed.free
    held = calibrate(views, model="opencv", image_size=cam.size, init=cam, fix=("k1", "k3"))
    assert held.camera.k1 == cam.k1 and held.camera.k3 == cam.k3
    assert dense_error(cam, held.camera, math.radians(25)) < 1e-3


def test_init_of_another_model_starts_the_calibration():
    cam, _ = _true_camera(_mid, "double_sphere")
    views, poses = synthetic_views(cam, BOARD, 8, max_angle=math.radians(80), rng=np.random.default_rng(5))
    start = camgeo.KannalaBrandt(width=W, height=H, fx=190, fy=190, cx=W / 2, cy=H / 2)
    res = calibrate(views, model="double_sphere", image_size=cam.size, init=start)
    assert dense_error(cam, res.camera, max_incidence(views, poses)) < 1e-3


def test_model_aliases_and_unknown_names():
    cam, _ = _true_camera(_mid, "kannala_brandt")
    views, _ = synthetic_views(cam, BOARD, 6, max_angle=math.radians(60), rng=np.random.default_rng(6))
    assert calibrate(views, model="kb", image_size=cam.size).model == "kannala_brandt"
    assert all(camgeo.model_class(v) for v in MODEL_ALIASES.values())
    with pytest.raises(ValueError, match="Did you mean 'kannala_brandt'"):
        calibrate(views, model="kannala_brant", image_size=cam.size)
    with pytest.raises(ValueError, match="panorama"):
        calibrate(views, model="equirectangular", image_size=cam.size)
    with pytest.raises(ValueError, match=r"fix names unknown parameter\(s\) \['k9'\]"):
        calibrate(views, model="kb", image_size=cam.size, fix=("k9",))


# ------------------------------------------------------------------------------------ bad inputs
class _Board:
    """A stand-in for camgeo.Board: 'finds' given corners in arrays marked with a value."""

    def __init__(self, table):
        self.table = table

    def detect(self, image, camera=None):
        key = int(image.flat[0])
        obj, uv = self.table.get(key, (np.zeros((0, 3)), np.zeros((0, 2))))
        return SimpleNamespace(ids=np.arange(len(obj)), image_points=uv, object_points=obj,
                               image_size=(image.shape[1], image.shape[0]), found=len(obj) > 0)


def test_photos_without_a_board_are_skipped_and_none_is_one_line_error():
    blank = [np.zeros((H, W), np.uint8) for _ in range(3)]
    with pytest.raises(EstimationError, match=r"^no board found in any of the 3 photos$"):
        calibrate(blank, board=_Board({}))
    cam, _ = _true_camera(_mid, "kannala_brandt")
    views, _ = synthetic_views(cam, BOARD, 6, max_angle=math.radians(60), rng=np.random.default_rng(8))
    table = {k + 1: v for k, v in enumerate(views)}
    photos = [np.full((H, W), k + 1, np.uint8) for k in range(6)]
    photos.insert(2, np.zeros((H, W), np.uint8))
    seen = []
    res = calibrate(photos, board=_Board(table), progress=lambda i, n: seen.append((i, n)))
    assert res.dropped == {2: "no board found"} and res.views_used == [0, 1, 3, 4, 5, 6]
    assert seen[-1] == (7, 7) and "no board found" in res.summary()
    with pytest.raises(ValueError, match="board="):
        calibrate(photos)


def test_photos_of_different_sizes_and_files_that_are_not_images(tmp_path):
    board = _Board({1: (BOARD, np.random.default_rng(0).uniform(0, 400, (len(BOARD), 2)))})
    with pytest.raises(ValueError, match="different sizes"):
        calibrate([np.ones((H, W), np.uint8), np.ones((H + 2, W), np.uint8)], board=board)
    bad = tmp_path / "notes.png"
    bad.write_text("not an image")
    pytest.importorskip("cv2")
    with pytest.raises(ValueError, match="notes.png is not an image"):
        calibrate([str(bad)], board=board)
    with pytest.raises(FileNotFoundError, match="missing.png"):
        calibrate([str(tmp_path / "missing.png")], board=board)


def test_correspondences_of_the_wrong_shape_or_without_image_size():
    obj, uv = BOARD, np.zeros((len(BOARD), 2))
    with pytest.raises(ValueError, match=r"images_or_views\[1\]: object points must be \(N, 3\)"):
        calibrate([(obj, uv), (obj[:, :2], uv)], image_size=(W, H))
    with pytest.raises(ValueError, match=r"images_or_views\[0\].*same N"):
        calibrate([(obj, uv[:-1])], image_size=(W, H))
    with pytest.raises(ValueError, match="image_size"):
        calibrate([(obj, uv)])
    with pytest.raises(ValueError, match="not finite"):
        calibrate([(obj, np.full_like(uv, np.nan))], image_size=(W, H))
    with pytest.raises(TypeError, match="got one pair"):
        calibrate((obj, uv), image_size=(W, H))
    with pytest.raises(TypeError, match="list of photos"):
        calibrate(obj, image_size=(W, H))
    with pytest.raises(EstimationError, match=r"3 corners \(< 6\)"):
        calibrate([(obj[:3], uv[:3])], image_size=(W, H))
    with pytest.raises(ValueError, match="robust"):
        calibrate([(obj, uv)], image_size=(W, H), robust="l1")


def _fronto_parallel(cam, n, rng, noise):
    views = []
    while len(views) < n:
        R = so3_exp(np.array([0.0, 0.0, rng.uniform(-3, 3)]))
        t = np.array([rng.uniform(-0.25, 0.05), rng.uniform(-0.2, 0.0), rng.uniform(0.5, 0.9)])
        uv, ok = cam.project(BOARD @ R.T + t)
        uv = uv + rng.normal(0, noise, uv.shape)
        ok &= cam.contains(uv)
        if ok.mean() > 0.8:
            views.append((BOARD[ok], uv[ok]))
    return views


@pytest.mark.parametrize("noise", [0.0, 0.3])
def test_fronto_parallel_boards_leave_the_focal_length_unobservable(noise):
    cam = camgeo.Pinhole(width=W, height=H, fx=420, fy=420, cx=321, cy=238)
    views = _fronto_parallel(cam, 8, np.random.default_rng(9), noise)
    with pytest.raises(EstimationError, match="focal length"):
        calibrate(views, model="pinhole", image_size=cam.size)
    # the same lens from tilted boards is fine
    good, _ = synthetic_views(cam, BOARD, 8, max_angle=math.radians(25), noise=noise, rng=np.random.default_rng(9))
    assert abs(calibrate(good, model="pinhole", image_size=cam.size).camera.fx - 420) < 2


def test_one_view_cannot_fix_focal_length_and_principal_point():
    cam = camgeo.Pinhole(width=W, height=H, fx=420, fy=420, cx=321, cy=238)
    views, _ = synthetic_views(cam, BOARD, 2, max_angle=math.radians(25), noise=0.3, rng=np.random.default_rng(1))
    with pytest.raises(EstimationError, match="focal length and the principal point.*only 1 view"):
        calibrate(views[1:], model="pinhole", image_size=cam.size)


def test_a_perspective_model_for_a_fisheye_view_names_the_angle():
    cam, _ = _true_camera(_mid, "kannala_brandt")
    views, _ = synthetic_views(cam, BOARD, 8, max_angle=math.radians(95), rng=np.random.default_rng(3))
    with pytest.raises(EstimationError, match="cannot represent rays at 90 degrees"):
        calibrate(views, model="opencv", image_size=cam.size)


# -------------------------------------------------------------------------------------- outliers
def test_outlier_corners_and_views_are_dropped_and_reported():
    cam, _ = _true_camera(_mid, "kannala_brandt")
    views, poses = synthetic_views(cam, BOARD, 10, max_angle=math.radians(80), noise=0.2,
                                   rng=np.random.default_rng(11), span=math.radians(60))
    rng = np.random.default_rng(1)
    clean = [v if k != 6 else (v[0][np.arange(len(v[0])) != 5], v[1][np.arange(len(v[0])) != 5])
             for k, v in enumerate(views) if k != 4]
    views[4] = (views[4][0], views[4][1] + rng.normal(0, 15, views[4][1].shape))  # a misdetected board
    views[6][1][5] += [12.0, -7.0]  # one bad corner
    with pytest.warns(CalibrationWarning, match="dropped as outliers"):
        res = calibrate(views, image_size=cam.size)
    assert 4 in res.dropped and res.dropped[4].startswith("outlier view") and 4 not in res.views_used
    k = res.views_used.index(6)
    assert not res.inliers[k][5] and res.inliers[k].sum() == len(views[6][0]) - 1
    # what is left is the clean data: the same calibration as without the bad board and corner
    ref = calibrate(clean, image_size=cam.size, outlier_sigma=None)
    assert res.rms == pytest.approx(ref.rms, rel=1e-6)
    assert dense_error(ref.camera, res.camera, max_incidence(views, poses)) < 1e-4
    assert len(res.residuals[k]) == len(views[6][0]) and len(res.per_view_rms) == len(res.views_used)


def test_summary_lists_parameters_views_and_skips():
    cam, _ = _true_camera(_mid, "double_sphere")
    views, _ = synthetic_views(cam, BOARD, 6, max_angle=math.radians(80), noise=0.2, rng=np.random.default_rng(12))
    res = calibrate(views + [(BOARD[:4], views[0][1][:4])], model="ds", image_size=cam.size)
    text = res.summary()
    for word in ("double_sphere", "xi", "alpha", "+-", "rms", "6: 4 corners (< 6)"):
        assert word in text
    assert set(res.std) == set(cam.param_names) and all(s > 0 for s in res.std.values())
    assert res.covariance.shape == (6, 6) and np.allclose(np.sqrt(np.diag(res.covariance)), list(res.std.values()))


# ---------------------------------------------------------------------------------- model choice
def test_compare_models_ranks_by_held_out_error():
    cam = _true_camera(_mid, "double_sphere")[0].replace(xi=-0.25, alpha=0.65, fx=150.0, fy=150.0)
    views, _ = synthetic_views(cam, BOARD, 10, max_angle=math.radians(90), noise=0.2, rng=np.random.default_rng(13))
    table = compare_models(views, models=("ds", "ucm", "pinhole"), image_size=cam.size, holdout=0.3)
    assert [r.model for r in table.rows] == ["double_sphere", "unified", "pinhole"]
    assert table.best == "double_sphere"  # the true model predicts the held-back views best
    ds, ucm, pin = table.rows
    assert ds.holdout_rms < 0.4 < ucm.holdout_rms < pin.holdout_rms
    assert len(table.holdout) == 3 and not set(table.holdout) & set(table.results["double_sphere"].views_used)
    text = str(table)
    assert "held-out" in text and "double_sphere" in text
    wide = compare_models(views, models=("kb", "opencv"), image_size=cam.size, holdout=0, fix=("k3",))
    assert wide.rows[-1].model == "opencv" and "failed" in wide.table() and wide.best == "kannala_brandt"
    with pytest.raises(ValueError, match="fewer than 3"):
        compare_models(views[:4], models=("ds",), image_size=cam.size, holdout=2)


# ------------------------------------------------------------------------------------ photo path
def test_photos_rendered_through_a_fisheye_calibrate_end_to_end(tmp_path):
    """ChArUco photos rendered by camgeo.calib.synthetic (blur, noise, boards up to 65 degrees off-axis) and
    one blank photo: detection, skipping, calibration; the same from files."""
    cv2 = pytest.importorskip("cv2")
    from camgeo.calib.synthetic import random_board_pose, render_board

    cam = camgeo.KannalaBrandt(width=480, height=360, fx=150, fy=150.3, cx=241, cy=178, k1=0.02, k2=-0.005)
    board = camgeo.Board.charuco(9, 7, 0.03, 0.022)
    rng = np.random.default_rng(0)
    photos, truth = [], []
    for off in (0, 25, 40, 55, 60, 30, 45, 50, 65):
        R, t = random_board_pose(board, off, 0.22, rng, max_tilt_deg=40)
        img, tr = render_board(board, cam, R, t, blur_px=0.5, noise=2.0, rng=rng, supersample=8)
        photos.append(img)
        truth.append((R, t))
    photos.insert(4, np.full_like(photos[0], 128))
    res = calibrate(photos, board=board)
    assert res.dropped == {4: "no board found"} and len(res.views_used) == 9
    assert res.rms < 0.3 and abs(res.camera.fx / cam.fx - 1) < 0.01
    covered = max(float(np.arccos(np.clip((board.points @ R.T + t)[:, 2] / np.linalg.norm(board.points @ R.T + t,
                                                                                              axis=1), -1, 1)).max())
                  for R, t in truth)
    assert dense_error(cam, res.camera, min(covered, math.radians(80))) < 1.0
    R_est, _ = res.poses[3]
    assert np.degrees(np.linalg.norm(R_est - truth[3][0]) / math.sqrt(2)) < 1.0  # board 55 degrees off-axis
    paths = []
    for k in (0, 1, 2, 4, 5):
        paths.append(str(tmp_path / f"p{k}.png"))
        cv2.imwrite(paths[-1], photos[k])
    from_files = calibrate(paths, board=board, model="ds")
    from_arrays = calibrate([photos[k] for k in (0, 1, 2, 4, 5)], board=board, model="ds")
    assert from_files.camera == from_arrays.camera and from_files.dropped == {3: "no board found"}
