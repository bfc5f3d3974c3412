"""``pitch="auto"`` / ``roll="auto"`` in the predictor, its sequences and ``dac predict --gravity auto``.

Most tests stand in for :func:`camgeo.estimate_gravity` with a scripted estimator, so that what they
check is the predictor's use of an estimate (which angles it takes, the fallback, the smoothing,
what is written), not the estimator's accuracy (tests/test_gravity.py).  The last test runs the real
estimator on a rendered room.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("cv2")

import camgeo  # noqa: E402
import dac_models  # noqa: E402
from camgeo.calib.gravity import pitch_roll_from_up, up_from_pitch_roll  # noqa: E402
from dac_models import cli  # noqa: E402
from dac_models.data.io import write_rgb  # noqa: E402
from dac_models.data.render import render_view  # noqa: E402
from dac_models.infer import DepthAnyCamera, save_model  # noqa: E402
from dac_models.infer.gravity import GravityInfo, GravitySmoother, GravityWarning  # noqa: E402

CAM = camgeo.Pinhole(width=64, height=48, fx=45, fy=45, cx=31.5, cy=23.5)


class _Est:
    def __init__(self, pitch: float, roll: float, confidence: float = 0.9):
        self.pitch, self.roll, self.confidence = pitch, roll, confidence
        self.up = up_from_pitch_roll(pitch, roll)


class Scripted:
    """Stands in for camgeo.estimate_gravity: answers from a list (an exception instance is raised)."""

    def __init__(self, answers):
        self.answers = list(answers)
        self.calls = []

    def __call__(self, image, camera, prior_up=None, **kw):
        self.calls.append({"shape": np.asarray(image).shape, "camera": camera, "prior_up": prior_up, **kw})
        a = self.answers[min(len(self.calls) - 1, len(self.answers) - 1)]
        if isinstance(a, Exception):
            raise a
        return a


@pytest.fixture(scope="module")
def dac():
    torch.manual_seed(0)
    return DepthAnyCamera(dac_models.create_model("dac_tiny").eval(), device="cpu")


@pytest.fixture(scope="module")
def image():
    return render_view(CAM, seed=4).image


def test_auto_uses_the_estimate_and_equals_giving_it(dac, image, monkeypatch):
    est = Scripted([_Est(0.21, -0.04)])
    monkeypatch.setitem(vars(camgeo), "estimate_gravity", est)
    auto = dac.predict(image, CAM, pitch="auto", roll="auto")
    given_ = dac.predict(image, CAM, pitch=0.21, roll=-0.04)
    assert len(est.calls) == 1 and est.calls[0]["camera"] == CAM and est.calls[0]["shape"] == (48, 64, 3)
    assert auto.pitch == pytest.approx(0.21) and auto.roll == pytest.approx(-0.04)
    assert auto.gravity.source == "estimated" and auto.gravity.confidence == pytest.approx(0.9)
    assert given_.gravity == GravityInfo(given_.pitch, given_.roll)  # numbers: "given", no estimate
    np.testing.assert_array_equal(auto.range, given_.range)


def test_only_the_angles_asked_for_are_estimated(dac, image, monkeypatch):
    monkeypatch.setitem(vars(camgeo), "estimate_gravity", Scripted([_Est(0.3, 0.2)]))
    pred = dac.predict(image, CAM, pitch="auto", roll=0.05)
    assert pred.pitch == pytest.approx(0.3) and pred.roll == pytest.approx(0.05)


def test_mask_reaches_the_estimator(dac, image, monkeypatch):
    est = Scripted([_Est(0.0, 0.0)])
    monkeypatch.setitem(vars(camgeo), "estimate_gravity", est)
    mask = np.ones((48, 64), bool)
    mask[:, :8] = False
    dac.predict(image, CAM, pitch="auto", roll="auto", mask=mask)
    assert np.array_equal(est.calls[0]["mask"], mask)


def test_failed_estimate_warns_and_falls_back_to_level(dac, image, monkeypatch):
    monkeypatch.setitem(vars(camgeo), "estimate_gravity", Scripted([camgeo.EstimationError("no straight lines")]))
    with pytest.warns(GravityWarning, match="no straight lines.*level camera for pitch$"):
        pred = dac.predict(image, CAM, pitch="auto", roll=0.1)
    assert pred.pitch == 0.0 and pred.roll == pytest.approx(0.1)
    assert pred.gravity.source == "level" and pred.gravity.reason == "no straight lines"


def test_a_batch_estimates_each_image_and_names_the_failing_one(dac, image, monkeypatch):
    est = Scripted([_Est(0.1, 0.0), camgeo.EstimationError("featureless")])
    monkeypatch.setitem(vars(camgeo), "estimate_gravity", est)
    with pytest.warns(GravityWarning, match="of item 1"):
        a, b = dac.predict([image, image], [CAM, CAM], pitch="auto", roll="auto")
    assert (a.gravity.source, b.gravity.source) == ("estimated", "level")
    assert a.pitch == pytest.approx(0.1) and b.pitch == 0.0


def test_other_strings_are_rejected(dac, image):
    with pytest.raises((TypeError, ValueError), match="pitch"):
        dac.predict(image, CAM, pitch="level")


def test_smoother_weights_by_confidence_uses_the_prior_and_rounds(monkeypatch):
    truth = [(0.2, 0.03)] * 6
    noisy = [_Est(p + d, r - d, 0.8) for (p, r), d in zip(truth, (0.02, -0.02, 0.015, -0.015, 0.01, -0.01))]
    est = Scripted(noisy)
    monkeypatch.setitem(vars(camgeo), "estimate_gravity", est)
    s = GravitySmoother("auto", "auto", alpha=0.3, step_deg=0.25)
    out = [s.update(np.zeros((48, 64, 3), np.float32), CAM) for _ in truth]
    assert est.calls[0]["prior_up"] is None
    for call, prev in zip(est.calls[1:], out):  # the running direction is the next frame's prior
        assert pitch_roll_from_up(call["prior_up"]) == pytest.approx((prev.pitch, prev.roll), abs=math.radians(0.13))
    step = math.radians(0.25)
    for g in out:
        assert g.source == "smoothed"
        assert g.pitch / step == pytest.approx(round(g.pitch / step), abs=1e-9)
    # averaging beats the last noisy frame: within 0.4 degrees of the truth (frame noise up to 1.1 degrees)
    assert abs(out[-1].pitch - 0.2) < math.radians(0.4) and abs(out[-1].roll - 0.03) < math.radians(0.4)


def test_smoother_every_and_failed_frames_keep_the_running_value(monkeypatch):
    est = Scripted([_Est(0.1, 0.0), camgeo.EstimationError("blurred"), _Est(0.1, 0.0)])
    monkeypatch.setitem(vars(camgeo), "estimate_gravity", est)
    s = GravitySmoother("auto", 0.0, every=2, step_deg=0)
    img = np.zeros((48, 64, 3), np.float32)
    first = s.update(img, CAM)
    assert s.update(img, CAM) is first and len(est.calls) == 1  # frame 1 not due
    with pytest.warns(GravityWarning, match="keeping the sequence's running estimate"):
        third = s.update(img, CAM)
    assert third.pitch == pytest.approx(0.1) and third.roll == 0.0
    with pytest.raises(ValueError, match="every"):
        GravitySmoother("auto", 0.0, every=0)
    with pytest.raises(ValueError, match="alpha"):
        GravitySmoother("auto", 0.0, alpha=0.0)


def test_video_auto_smooths_and_reuses_plans(dac, image, monkeypatch):
    ests = [_Est(0.2 + 0.001 * (-1) ** i, 0.0) for i in range(6)]
    monkeypatch.setitem(vars(camgeo), "estimate_gravity", Scripted(ests))
    n_plans = len(dac.plans)
    preds = list(dac.predict_video([image] * 6, CAM, pitch="auto", roll="auto", batch_size=3))
    assert [p.frame.index for p in preds] == list(range(6))
    assert all(p.gravity.source == "smoothed" for p in preds)
    assert all(abs(p.pitch - 0.2) < math.radians(0.2) for p in preds)
    # +-0.06 degree jitter, rounded to 0.25 degrees: at most two distinct views (plans), not six
    assert len({p.pitch for p in preds}) <= 2 and len(dac.plans) - n_plans <= 3
    with pytest.raises(ValueError, match="view=None"):
        dac.predict_video([image], CAM, pitch="auto", view=camgeo.ErpView.from_angles(pitch=0.1))


@pytest.fixture()
def cli_setup(tmp_path):
    torch.manual_seed(0)
    weights = save_model(dac_models.create_model("dac_tiny"), tmp_path / "w" / "tiny.safetensors")
    camgeo.save_camera(CAM, tmp_path / "cam.json")
    (tmp_path / "imgs").mkdir()
    for i in range(2):
        write_rgb(tmp_path / "imgs" / f"view{i}.png", render_view(CAM, seed=10 + i).image)
    return tmp_path, weights


def test_cli_gravity_auto_writes_the_values_used(cli_setup, monkeypatch):
    root, weights = cli_setup
    monkeypatch.setitem(vars(camgeo), "estimate_gravity", Scripted([_Est(0.2, 0.05, 0.7),
                                                              camgeo.EstimationError("no lines")]))
    base = ["--camera", str(root / "cam.json"), "--weights", str(weights), "--no-progress", "--no-ply",
            "--no-preview"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", GravityWarning)
        assert cli.main(["predict", str(root / "imgs"), *base, "--gravity", "auto", "-o", str(root / "out")]) == 0
    m0 = json.loads((root / "out" / "view0_meta.json").read_text())
    m1 = json.loads((root / "out" / "view1_meta.json").read_text())
    assert m0["pitch_deg"] == pytest.approx(math.degrees(0.2)) and m0["roll_deg"] == pytest.approx(math.degrees(0.05))
    assert m0["gravity"] == {"source": "estimated", "pitch_deg": m0["pitch_deg"], "roll_deg": m0["roll_deg"],
                             "confidence": pytest.approx(0.7)}
    assert m1["gravity"]["source"] == "level" and m1["gravity"]["reason"] == "no lines" and m1["pitch_deg"] == 0


def test_cli_gravity_auto_on_a_sequence(cli_setup, monkeypatch):
    root, weights = cli_setup
    monkeypatch.setitem(vars(camgeo), "estimate_gravity", Scripted([_Est(-0.1, 0.02)]))
    rc = cli.main(["predict", str(root / "imgs" / "*.png"), "--sequence", "--camera", str(root / "cam.json"),
                   "--weights", str(weights), "--no-progress", "--no-preview", "--gravity", "auto",
                   "-o", str(root / "seq")])
    assert rc == 0
    meta = json.loads(next((root / "seq").rglob("meta.json")).read_text())
    frames = meta["gravity"]["frames"]
    assert [f["name"] for f in frames] == meta["names"] and meta["gravity"]["level_fallbacks"] == 0
    assert all(f["source"] == "smoothed" and abs(f["pitch_deg"] + math.degrees(0.1)) <= 0.125 for f in frames)


def test_cli_gravity_auto_refuses_given_angles(cli_setup, capsys):
    root, weights = cli_setup
    rc = cli.main(["predict", str(root / "imgs"), "--camera", str(root / "cam.json"), "--weights", str(weights),
                   "--gravity", "auto", "--pitch-deg", "3", "-o", str(root / "o")])
    assert rc != 0 and "drop --pitch-deg" in capsys.readouterr().err


@pytest.mark.parametrize("pitch, roll", [(0.25, -0.05), (-0.35, 0.08)])
def test_auto_recovers_the_pose_of_a_rendered_room(dac, pitch, roll):
    """End to end, with the real estimator: a Manhattan room seen by a 200 degree fisheye at a known pose."""
    from camgeo.calib._room import render_room

    kb = camgeo.load_camera(Path(camgeo.__file__).parent / "examples" / "kb_fisheye_200.json")
    cam = kb.scaled(480 / kb.width)
    img = render_room(cam, pitch=pitch, roll=roll, seed=2, color=True)
    pred = dac.predict(img, cam, pitch="auto", roll="auto")
    assert pred.gravity.source == "estimated" and pred.gravity.confidence > 0.5
    err = math.degrees(math.acos(min(1.0, float(up_from_pitch_roll(pred.pitch, pred.roll)
                                                @ up_from_pitch_roll(pitch, roll)))))
    assert err < 1.0, err  # the estimator's accuracy is tested in tests/test_gravity.py; 1 deg: the median
