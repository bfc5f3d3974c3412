"""camgeo.calibrate_rig: cameras seeing one board at the same times -> a Rig the writers save and read back."""

from __future__ import annotations

import math

import numpy as np
import pytest

import camgeo
from camgeo.calib import EstimationError
from camgeo.calib._calib_init import so3_exp
from camgeo.calib._calib_synth import dense_error, grid_points, synthetic_views
from camgeo.calib.calibrate import calibrate_rig

BOARD = grid_points(6, 7, 0.04)
SIZE = (640, 480)
KB = camgeo.KannalaBrandt(width=640, height=480, fx=200, fy=201, cx=322, cy=238, k1=0.02, k2=-0.01, k3=0.003,
                          k4=-0.0005)
DS = camgeo.model_class("double_sphere")(width=640, height=480, fx=170, fy=170.5, cx=318, cy=242, xi=-0.1, alpha=0.6)


def _T(rotvec, t):
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = so3_exp(np.asarray(rotvec, float)), t
    return T


def _rig_views(cams, T_cam_ref, n, noise, seed, min_corners=10, gen=0, max_deg=60):
    """Per camera a list over times (None where it does not see enough of the board) and the board poses
    T_ref_board, drawn as camera ``gen`` sees them (up to ``max_deg`` off its axis)."""
    rng = np.random.default_rng(seed)
    _, poses = synthetic_views(cams[gen], BOARD, n, max_angle=math.radians(max_deg), rng=rng,
                               span=math.radians(60), min_fraction=0.0)
    T_ref_gen = np.linalg.inv(T_cam_ref[gen])
    poses = [(T_ref_gen[:3, :3] @ R, T_ref_gen[:3, :3] @ t + T_ref_gen[:3, 3]) for R, t in poses]
    out = [[] for _ in cams]
    for R, t in poses:
        p_ref = BOARD @ R.T + t
        for c, (cam, T) in enumerate(zip(cams, T_cam_ref)):
            uv, ok = cam.project(p_ref @ T[:3, :3].T + T[:3, 3])
            uv = uv + rng.normal(0.0, noise, uv.shape)
            ok &= cam.contains(uv, margin=1.0)
            out[c].append((BOARD[ok], uv[ok]) if ok.sum() >= min_corners else None)
    return out, poses


def test_two_camera_rig_round_trip_and_writers(tmp_path):
    T10 = _T([0.02, 0.3, -0.01], [-0.12, 0.003, 0.01])
    views, poses = _rig_views([KB, DS], [np.eye(4), T10], 10, 0.0, 1)
    res = calibrate_rig(views, models=("kb", "ds"), image_sizes=SIZE)
    rig = res.rig
    assert rig.names == ["cam0", "cam1"] and list(rig.transforms) == [("cam1", "cam0")]
    assert np.allclose(rig.transform("cam1", "cam0"), T10, atol=1e-7)
    for name, true in (("cam0", KB), ("cam1", DS)):
        assert rig[name].model == true.model
        assert dense_error(true, rig[name], math.radians(80)) < 1e-4
    k = res.times_used[3]
    assert np.allclose(res.poses[k][0], poses[k][0], atol=1e-6) and np.allclose(res.poses[k][1], poses[k][1], atol=1e-7)
    assert res.rms < 1e-4 and set(res.rms_per_camera) == {"cam0", "cam1"}
    assert {"cam0.fx", "cam1.alpha", "cam1.rx", "cam1.tz"} <= set(res.std)

    camgeo.save_rig(rig, tmp_path / "camchain.yaml", "kalibr")
    back = camgeo.load_rig(tmp_path / "camchain.yaml")
    assert back.cameras == rig.cameras
    assert np.allclose(back.transform("cam1", "cam0"), rig.transform("cam1", "cam0"), atol=1e-12)
    kb_rig = camgeo.Rig({"cam0": rig["cam0"], "cam1": rig["cam0"].replace(fx=190.0)}, rig.transforms)
    camgeo.save_rig(kb_rig, tmp_path / "orb.yaml", "orbslam3")  # ORB-SLAM3 stores pinhole / KB pairs
    back = camgeo.load_rig(tmp_path / "orb.yaml")
    assert np.allclose(back.transform("cam1", "cam0"), rig.transform("cam1", "cam0"), atol=1e-6)
    camgeo.save_rig(rig, tmp_path / "calib.json", "basalt", imu="cam0")  # camera-only: cam0 is the body frame
    back = camgeo.load_rig(tmp_path / "calib.json")
    assert back["cam0"] == rig["cam0"] and back["cam1"] == rig["cam1"]
    assert np.allclose(back.transform("cam1", "cam0"), rig.transform("cam1", "cam0"), atol=1e-12)


def test_chained_rig_with_noise_and_a_mapping_of_cameras():
    """cam2 never sees the board with cam0, only with cam1: its extrinsics chain through cam1."""
    cams = [KB, KB.replace(fx=210.0, fy=210.0, cx=318.0), DS]
    Ts = [np.eye(4), _T([0.0, 1.3, 0.0], [-0.2, 0.0, 0.05]), _T([0.0, 2.6, 0.0], [-0.35, 0.0, 0.2])]
    views, _ = _rig_views(cams, Ts, 36, 0.3, 2, gen=1, max_deg=85)
    both02 = sum(a is not None and b is not None for a, b in zip(views[0], views[2]))
    views[2] = [v if views[0][k] is None else None for k, v in enumerate(views[2])]  # never together with cam0
    assert both02 > 0 and sum(v is not None for v in views[2]) >= 5
    named = {"left": views[0], "mid": views[1], "right": views[2]}
    res = calibrate_rig(named, models={"left": "kb", "mid": "kb", "right": "ds"}, image_sizes=[SIZE] * 3)
    assert res.rig.names == ["left", "mid", "right"]
    for name, T in (("mid", Ts[1]), ("right", Ts[2])):
        got = res.rig.transform(name, "left")
        Re = got[:3, :3] @ T[:3, :3].T  # the small rotation the estimate is off by, on the left
        rot = np.array([Re[2, 1] - Re[1, 2], Re[0, 2] - Re[2, 0], Re[1, 0] - Re[0, 1]]) / 2
        dt = got[:3, 3] - T[:3, 3]
        # within 4 reported standard deviations per component, and sane in absolute terms
        for err, keys in ((rot, "rx ry rz"), (dt, "tx ty tz")):
            sd = np.array([res.std[f"{name}.{k}"] for k in keys.split()])
            assert np.all(np.abs(err) < 4 * sd), (name, err, sd)
        assert np.linalg.norm(rot) < math.radians(1) and np.linalg.norm(dt) < 0.01
    assert abs(res.sigma / 0.3 - 1) < 0.15
    text = res.summary()
    assert "T_right_left" in text and "baseline" in text and "double_sphere" in text
    assert np.isnan(res.per_view_rms["right"][[k for k, v in enumerate(views[2]) if v is None]]).all()


def test_a_camera_never_seen_with_the_others_is_an_error():
    T10 = _T([0.0, 0.3, 0.0], [-0.1, 0.0, 0.0])
    views, _ = _rig_views([KB, KB], [np.eye(4), T10], 8, 0.0, 3)
    n = len(views[0])
    views = [[v if k < n // 2 else None for k, v in enumerate(views[0])],
             [v if k >= n // 2 else None for k, v in enumerate(views[1])]]
    with pytest.raises(EstimationError, match=r"\['cam1'\] never saw the board at the same time as 'cam0'"):
        calibrate_rig(views, image_sizes=SIZE)


def test_rig_inputs_are_checked():
    views, _ = _rig_views([KB, KB], [np.eye(4), _T([0, 0.2, 0], [-0.1, 0, 0])], 6, 0.0, 4)
    with pytest.raises(ValueError, match="one entry per time"):
        calibrate_rig([views[0], views[1][:-1]], image_sizes=SIZE)
    with pytest.raises(ValueError, match="3 entries for 2 cameras"):
        calibrate_rig(views, models=("kb", "kb", "ds"), image_sizes=SIZE)
    with pytest.raises(ValueError, match="one distinct name per camera"):
        calibrate_rig(views, names=("a", "a"), image_sizes=SIZE)
    with pytest.raises(EstimationError, match="camera 'cam1' has no view"):
        calibrate_rig([views[0], [None] * len(views[0])], image_sizes=SIZE)
    with pytest.raises(ValueError, match="image_size"):
        calibrate_rig(views)
