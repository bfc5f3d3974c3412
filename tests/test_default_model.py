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


def test_quality_floor_on_fixed_views(default: dac_models.DepthAnyCamera) -> None:
    cam = camgeo.Pinhole(width=160, height=120, fx=100.0, fy=100.0, cx=79.5, cy=59.5)  # 62 deg vertical FoV
    ds = SyntheticDataset([cam], seed=31337, length=4, max_pitch=math.radians(15), max_roll=math.radians(5),
                          **TRAIN_WORLD)
    m = evaluate(default, ds, use_gravity=True, invalid_pred="clip").metrics
    assert m["d1"] > 0.6 and m["abs_rel"] < 0.25, m


@pytest.mark.parametrize(
    "camera",
    [
        camgeo.Pinhole(width=128, height=96, fx=90.0, fy=90.0, cx=63.5, cy=47.5),  # like its training views
        camgeo.KannalaBrandt(width=128, height=128, fx=36.5, fy=36.5, cx=63.5, cy=63.5),  # ~200 deg, never seen
    ],
    ids=["pinhole", "fisheye200"],
)
def test_trained_beats_random_init(default: dac_models.DepthAnyCamera, camera) -> None:
    ds = SyntheticDataset([camera], seed=9, length=4, max_pitch=math.radians(20), max_roll=math.radians(5),
                          **TRAIN_WORLD)
    torch.manual_seed(0)
    untrained = dac_models.DepthAnyCamera(dac_models.create_model(default.model.config))
    kw = dict(use_gravity=True, invalid_pred="clip", aggregation="images")
    trained_rep = evaluate(default, ds, **kw)
    random_rep = evaluate(untrained, ds, **kw)
    assert trained_rep.metrics["abs_rel"] < random_rep.metrics["abs_rel"]
    assert trained_rep.metrics["d1"] > random_rep.metrics["d1"]


def test_prediction_is_metric_and_finite(default: dac_models.DepthAnyCamera) -> None:
    cam = camgeo.Equirectangular.full(64)
    sample = SyntheticDataset([cam], seed=5, length=1)[0]
    pred = default.predict(sample.image, cam)
    r = np.asarray(pred.range)[np.asarray(pred.valid)]
    assert r.size > 0.9 * cam.width * cam.height
    assert np.isfinite(r).all() and (r > 0).all()
    # indoor rooms of a few metres: the median prediction is within a factor 3 of the truth
    gt = np.asarray(sample.depth)[np.asarray(sample.valid)]
    assert 1 / 3 < np.median(r) / np.median(gt) < 3
