"""The shipped outdoor model ``dac_outdoor_synthetic``: it loads by name (checksum verified), states
its contract, and is trained for streets.

"Trained" is checked on fixed street views of world version 3 from scene seeds the training never
used, with the four texture families held out of its training: against the same architecture with
random weights, against the indoor default (which has never seen a street), and against a quality
floor well below the model card's numbers.
"""

from __future__ import annotations

import math
from typing import Any, List

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import camgeo  # noqa: E402
import dac_models  # noqa: E402
from dac_models.evaluate import evaluate  # noqa: E402
from dac_models.infer import default_config_path, default_weights_path  # noqa: E402
from dac_models.weights.checkpoint import OUTDOOR_MODEL_NAME, SHIPPED_MODELS  # noqa: E402

HELDOUT_TEXTURES = ["bricks", "marble", "dots", "parquet"]  # never in the street_w3 training cache


@pytest.fixture(scope="module")
def outdoor() -> dac_models.DepthAnyCamera:
    if not default_weights_path("outdoor").exists():
        pytest.fail(f"shipped outdoor weights missing: {default_weights_path('outdoor')}")
    return dac_models.DepthAnyCamera.outdoor()


def test_names_and_contract(outdoor: dac_models.DepthAnyCamera) -> None:
    import hashlib
    import json

    assert SHIPPED_MODELS["outdoor"] == OUTDOOR_MODEL_NAME
    cfg = outdoor.model.config
    assert cfg.name == OUTDOOR_MODEL_NAME
    assert cfg.depth_semantics == "range" and cfg.head == "idisc_erp" and cfg.backbone == "timm:resnet18"
    assert cfg.erp_height == 448 and tuple(cfg.patch_size) == (160, 224)
    assert cfg.depth_range[1] >= 80.0  # streets: lidar-like range up to 80 m
    meta = json.loads(default_config_path("outdoor").read_text(encoding="utf-8"))
    assert hashlib.sha256(default_weights_path("outdoor").read_bytes()).hexdigest() == meta["sha256"]
    assert default_weights_path("outdoor").stat().st_size < 100 * 2**20
    # the three ways to name it load the same files
    m = dac_models.load(OUTDOOR_MODEL_NAME)
    assert m.load_info.kind == "default" and m.load_info.weights == str(default_weights_path("outdoor"))
    a, b = outdoor.model.state_dict(), m.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in list(a)[:20])


def test_name_wins_over_a_folder_of_that_name_with_a_warning(tmp_path: Any, monkeypatch: Any) -> None:
    (tmp_path / "outdoor").mkdir()
    monkeypatch.chdir(tmp_path)
    with pytest.warns(UserWarning, match=r"\./outdoor"):
        m = dac_models.load("outdoor")
    assert m.config.name == OUTDOOR_MODEL_NAME


def _street_views(camera: Any, n: int = 8) -> List[Any]:
    from dac_models.data.render import render_view
    from dac_models.data.render.cache import view_seed

    # scene seeds of this set checked absent from the street_w3 training cache (8000 views) when
    # these floors were measured
    return [render_view(camera, view_seed(4242, i), kind="outdoor", world_version=3, max_pitch=math.radians(10),
                        max_roll=math.radians(5), textures=HELDOUT_TEXTURES).sample for i in range(n)]


STREET_PINHOLE = camgeo.Pinhole(width=160, height=120, fx=115.0, fy=115.0, cx=79.5, cy=59.5)  # 55 deg vertical


def _mei() -> Any:
    from camgeo.examples import load_example

    mei = load_example("kitti360_mei")
    return mei.scaled(128 / mei.height)


def _metrics(predictor: Any, views: List[Any]) -> Any:
    return evaluate(predictor, views, use_gravity=True, invalid_pred="clip").metrics


@pytest.fixture(scope="module")
def views() -> Any:
    return {"pinhole": _street_views(STREET_PINHOLE), "mei": _street_views(_mei())}


# Floors about 15 % below what the shipped weights score on these eight views each (pinhole d1 0.496,
# AbsRel 0.324; Mei d1 0.422, AbsRel 0.422) and far above the indoor default here (pinhole d1 0.158,
# AbsRel 0.600; Mei 0.099 / 0.659) and the same network untrained (0.039 / 0.778; 0.000 / 0.809).
FLOORS = {"pinhole": {"d1": 0.42, "abs_rel": 0.38}, "mei": {"d1": 0.36, "abs_rel": 0.49}}


@pytest.fixture(scope="module")
def ours(outdoor: dac_models.DepthAnyCamera, views: Any) -> Any:
    """The shipped outdoor model's metrics on both sets (computed once for the tests that compare them)."""
    return {which: _metrics(outdoor, v) for which, v in views.items()}


@pytest.mark.parametrize("which", ["pinhole", "mei"])
def test_quality_floor_on_fixed_street_views(ours: Any, which: str) -> None:
    m = ours[which]
    assert m["d1"] > FLOORS[which]["d1"], m
    assert m["abs_rel"] < FLOORS[which]["abs_rel"], m


@pytest.mark.parametrize("which", ["pinhole", "mei"])
def test_beats_random_init_and_the_indoor_default_on_streets(outdoor: dac_models.DepthAnyCamera, views: Any,
                                                              ours: Any, which: str) -> None:
    torch.manual_seed(0)
    untrained = dac_models.DepthAnyCamera(dac_models.create_model(outdoor.model.config))
    for other in (untrained, dac_models.DepthAnyCamera("default")):
        theirs = _metrics(other, views[which])
        assert ours[which]["d1"] > theirs["d1"] and ours[which]["abs_rel"] < theirs["abs_rel"], (ours[which], theirs)


def test_prediction_is_metric_and_finite_on_a_street_panorama(outdoor: dac_models.DepthAnyCamera) -> None:
    from dac_models.data.render import render_view

    cam = camgeo.Equirectangular.full(64)
    view = render_view(cam, 31337, kind="outdoor", world_version=3, max_pitch=0.0, max_roll=0.0)
    pred = outdoor.predict(view.image, cam)
    r = np.asarray(pred.range)[np.asarray(pred.valid)]
    assert r.size > 0.9 * cam.width * cam.height
    assert np.isfinite(r).all() and (r > 0).all()
    gt_ok = view.valid & (view.depth < view.sample.depth_cap)
    ratio = np.median(np.asarray(pred.range)[gt_ok & np.asarray(pred.valid)]) / np.median(view.depth[gt_ok])
    assert 1 / 1.5 < ratio < 1.5, ratio  # a 2x metric-scale error fails
