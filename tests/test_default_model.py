"""The shipped default model: it loads (checksum verified), states its contract, and is trained.

"Trained" is checked twice on fixed synthetic views from scene seeds the training never used:
against the same architecture with random weights, and against a quality floor (well below
the model card's numbers, far above what an untrained or wrongly loaded model reaches).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import camgeo  # noqa: E402
import dac_models  # noqa: E402
from dac_models.data.datasets.synthetic import SyntheticDataset  # noqa: E402
from dac_models.evaluate import evaluate  # noqa: E402
from dac_models.infer import default_config_path, default_weights_path  # noqa: E402

# the training world's families (the default model never saw bricks or sofas)
TRAIN_WORLD = dict(textures=["plain", "checker", "stripes", "waves", "tiles", "planks"],
                   furniture=["table", "chair", "shelf", "bed", "cabinet", "stairs"])


@pytest.fixture(scope="module")
def default() -> dac_models.DepthAnyCamera:
    if not default_weights_path().exists():
        pytest.fail(f"shipped default weights missing: {default_weights_path()}")
    return dac_models.DepthAnyCamera("default")


def test_contract(default: dac_models.DepthAnyCamera) -> None:
    import hashlib
    import json

    cfg = default.model.config
    assert cfg.depth_semantics == "range"
    assert cfg.head == "idisc_erp"
    assert cfg.backbone == "timm:resnet18"
    assert cfg.erp_height == 448 and tuple(cfg.patch_size) == (160, 224)
    n = sum(p.numel() for p in default.model.parameters())
    assert n < 25_000_000  # the weights file stays far below 100 MB
    meta = json.loads(default_config_path().read_text(encoding="utf-8"))
    assert hashlib.sha256(default_weights_path().read_bytes()).hexdigest() == meta["sha256"]
    assert default_weights_path().stat().st_size < 100 * 2**20


PINHOLE = camgeo.Pinhole(width=160, height=120, fx=100.0, fy=100.0, cx=79.5, cy=59.5)  # 62 deg vertical FoV
FISHEYE = camgeo.KannalaBrandt(width=128, height=128, fx=36.5, fy=36.5, cx=63.5, cy=63.5)  # ~200 deg, never seen


def _views(camera) -> SyntheticDataset:
    return SyntheticDataset([camera], seed=9, length=8, max_pitch=math.radians(20), max_roll=math.radians(5),
                            **TRAIN_WORLD)


def _metrics(predictor, camera):
    return evaluate(predictor, _views(camera), use_gravity=True, invalid_pred="clip").metrics


# Floors about 15 % below what the shipped weights score on these eight views (pinhole d1 0.542,
# SILog 25.8; fisheye d1 0.548, AbsRel 0.273) and far above the same network untrained
# (pinhole d1 0.24, SILog 33; fisheye d1 0.05, AbsRel 0.60).
@pytest.mark.parametrize(
    "camera, floor",
    [(PINHOLE, {"d1": 0.46, "silog": 29.7}), (FISHEYE, {"d1": 0.47, "abs_rel": 0.31})],
    ids=["pinhole", "fisheye200"],
)
def test_quality_floor_on_fixed_views(default: dac_models.DepthAnyCamera, camera, floor) -> None:
    m = _metrics(default, camera)
    assert m["d1"] > floor["d1"], m
    for k in ("silog", "abs_rel"):
        if k in floor:
            assert m[k] < floor[k], m


@pytest.mark.parametrize("camera", [PINHOLE, FISHEYE], ids=["pinhole", "fisheye200"])
def test_trained_beats_random_init(default: dac_models.DepthAnyCamera, camera) -> None:
    torch.manual_seed(0)
    untrained = dac_models.DepthAnyCamera(dac_models.create_model(default.model.config))
    trained_m, random_m = _metrics(default, camera), _metrics(untrained, camera)
    assert trained_m["d1"] > random_m["d1"]
    assert trained_m["silog"] < random_m["silog"]
    if camera is FISHEYE:
        # not asserted on pinholes: there the shipped model's pooled AbsRel (about 0.5, it
        # overestimates close views) is no better than an untrained network's near-constant
        # output; the model card says so
        assert trained_m["abs_rel"] < random_m["abs_rel"]


def test_prediction_is_metric_and_finite(default: dac_models.DepthAnyCamera) -> None:
    cam = camgeo.Equirectangular.full(64)
    sample = SyntheticDataset([cam], seed=5, length=1)[0]
    pred = default.predict(sample.image, cam)
    r = np.asarray(pred.range)[np.asarray(pred.valid)]
    assert r.size > 0.9 * cam.width * cam.height
    assert np.isfinite(r).all() and (r > 0).all()
    # indoor rooms of a few metres: the median prediction is within a factor 1.5 of the truth
    # (dac_r18_synthetic gives 0.85 here; a 2x or 3x metric-scale error fails either way)
    gt = np.asarray(sample.depth)[np.asarray(sample.valid)]
    assert 1 / 1.5 < np.median(r) / np.median(gt) < 1.5
