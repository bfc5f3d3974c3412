"""Checkpoints and configs: non-finite weights refused, unknown keys named, dotted overrides merge.

(issue 15: checkpoints / configs)
"""

from __future__ import annotations

import warnings

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

import dac_models  # noqa: E402
from dac_models.train import load_config  # noqa: E402
from dac_models.weights import checkpoint  # noqa: E402


@pytest.fixture(scope="module")
def tiny():
    torch.manual_seed(0)
    return dac_models.create_model("dac_tiny")


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_weights_refused(tiny, tmp_path, bad):
    model = dac_models.create_model(tiny.config)
    model.load_state_dict(tiny.state_dict())
    name, p = list(model.named_parameters())[3]
    with torch.no_grad():
        p.view(-1)[1] = bad
    path = checkpoint.save_model(model, tmp_path / "m.safetensors")
    with pytest.raises(checkpoint.CheckpointError, match=r"NaN or inf.*" + name.replace(".", r"\.")):
        checkpoint.load_model(path)
    # the same weights without the bad value load
    with torch.no_grad():
        p.view(-1)[1] = 0.0
    checkpoint.load_model(checkpoint.save_model(model, tmp_path / "ok.safetensors"))


def test_nan_training_checkpoint_refused_on_resume(tiny, tmp_path):
    state = {k: v.clone() for k, v in tiny.state_dict().items()}
    key = next(k for k, v in state.items() if k.endswith("running_mean"))
    state[key][0] = float("nan")  # a NaN buffer (BatchNorm statistics of a diverged run)
    from safetensors.torch import save_file

    ck = tmp_path / "step"
    ck.mkdir()
    save_file(state, str(ck / "model.safetensors"))
    with pytest.raises(checkpoint.CheckpointError, match=key.replace(".", r"\.")):
        checkpoint.load_checkpoint_weights(ck)


def test_inf_buffers_allowed_inf_parameters_not(tiny):
    state = dict(tiny.state_dict())
    buf = next(k for k in state if k.endswith("running_var"))
    checkpoint.check_finite_state({buf: torch.tensor([float("inf")])}, "x", tiny)  # a buffer may hold inf
    par = next(n for n, _ in tiny.named_parameters())
    with pytest.raises(checkpoint.CheckpointError, match="x: 1 tensor"):
        checkpoint.check_finite_state({par: torch.tensor([float("inf")])}, "x", tiny)


def test_official_config_unknown_keys_are_named():
    from dac_models.weights.official import OfficialConfigWarning, config_from_official, official_config_dict

    cfg = official_config_dict("dac_resnet101.indoor")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        config_from_official(cfg)  # the released configs warn about nothing
    cfg["model"]["pixel_decoder"]["hiden_dim"] = 128  # a misspelt network setting
    cfg["trainig"] = {}
    with pytest.warns(OfficialConfigWarning, match=r"model\.pixel_decoder\.hiden_dim") as rec:
        config_from_official(cfg)
    assert "trainig" in str(rec[0].message)


# ------------------------------------------------- checkpoint JSON keys (issue 28, items 5 and 8)
def _copy_with_json(src_weights, dst_dir, edit):
    import json
    import shutil

    dst = dst_dir / "m.safetensors"
    shutil.copy(src_weights, dst)
    doc = json.loads(src_weights.with_suffix(".json").read_text())
    edit(doc)
    dst.with_suffix(".json").write_text(json.dumps(doc))
    return dst


def test_unknown_checkpoint_json_keys_warn_naming_them(tmp_path):
    """The issue's reproducer: the shipped model's JSON with two stray keys loads with one warning naming both."""
    from dac_models.infer import DepthAnyCamera

    src = checkpoint.default_weights_path()
    if not src.is_file():
        pytest.skip("the shipped default weights are not built")
    path = _copy_with_json(src, tmp_path, lambda d: d.update({"unknown_top": {"x": 1}, "wieghts_scale": 3.0}))
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        DepthAnyCamera(str(path), device="cpu")
    named = [w for w in rec if issubclass(w.category, checkpoint.CheckpointWarning)]
    assert len(named) == 1, [str(w.message) for w in rec]
    assert "'unknown_top'" in str(named[0].message) and "'wieghts_scale'" in str(named[0].message)
    assert str(path.with_suffix(".json")) in str(named[0].message)
    with warnings.catch_warnings():  # the shipped JSON itself: not a word
        warnings.simplefilter("error")
        checkpoint.read_checkpoint_config(src)


def test_checkpoints_dac_models_writes_load_silently(tiny, tmp_path):
    """save_model's extra meta (listed under extra_keys), export and training checkpoints: no warning."""
    import json

    path = checkpoint.save_model(tiny, tmp_path / "t.safetensors", meta={"step": 3, "note": "mine", "run": {"a": 1}})
    assert json.loads(path.with_suffix(".json").read_text())["extra_keys"] == ["note", "run"]
    ck = checkpoint.write_training_checkpoint(tmp_path / "run", 5, tiny, {"step": 5, "model_config": tiny.config.to_dict(),
                                                                           "train_config": {}, "world_size": 1}, {})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, _, meta = checkpoint.read_checkpoint_config(path)
        assert meta["note"] == "mine" and meta["step"] == 3
        checkpoint.load_model(path)
        checkpoint.load_model(ck)
        checkpoint.export_checkpoint(tmp_path / "run", tmp_path / "exported.safetensors")
        checkpoint.load_model(tmp_path / "exported.safetensors")


_KEY = st.text(st.characters(codec="utf-8", exclude_categories=("Cs",)), min_size=1, max_size=12)


def test_fuzzed_checkpoint_json_keys(tiny, tmp_path):
    """Top-level keys added to a checkpoint JSON: each unknown one is named by the one warning, known ones
    (and those listed in extra_keys) are not; a key added inside model_config is a CheckpointError naming it."""
    import json

    path = checkpoint.save_model(tiny, tmp_path / "t.safetensors")
    base = json.loads(path.with_suffix(".json").read_text())

    @given(st.dictionaries(_KEY, st.one_of(st.none(), st.floats(allow_nan=False), st.text(max_size=3)), max_size=4),
           st.booleans())
    @settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
    def run(added, listed):
        doc = {**base, **{k: v for k, v in added.items() if k not in base}}
        if listed:
            doc["extra_keys"] = sorted(added)
        path.with_suffix(".json").write_text(json.dumps(doc))
        unknown = sorted(k for k in added if k not in checkpoint.KNOWN_JSON_KEYS and k not in base and not listed)
        with warnings.catch_warnings(record=True) as rec:
            warnings.simplefilter("always")
            checkpoint.read_checkpoint_config(path)
        named = [str(w.message) for w in rec if issubclass(w.category, checkpoint.CheckpointWarning)]
        assert len(named) == (1 if unknown else 0), (added, named)
        for k in unknown:
            assert repr(k) in named[0]

    run()
    doc = json.loads(json.dumps(base))
    doc["model_config"]["erp_heigth"] = 448
    path.with_suffix(".json").write_text(json.dumps(doc))
    with pytest.raises(checkpoint.CheckpointError, match="erp_heigth"):
        checkpoint.read_checkpoint_config(path)


def test_dotted_override_keeps_sibling_keys():
    base = load_config("default_synthetic")
    cfg = load_config("default_synthetic", {"data.train.cameras.random_pinholes.size": [192, 256]})
    tr = cfg["data"]["train"]
    assert tr["dataset"] == base["data"]["train"]["dataset"] and tr["kwargs"] == base["data"]["train"]["kwargs"]
    assert tr["cameras"]["random_pinholes"]["size"] == [192, 256]
    others = {k: v for k, v in tr["cameras"]["random_pinholes"].items() if k != "size"}
    assert others == {k: v for k, v in base["data"]["train"]["cameras"]["random_pinholes"].items() if k != "size"}
    # a whole mapping given for data.train still replaces it (another dataset has other kwargs)
    cfg = load_config("default_synthetic", {"data.train": {"dataset": "synthetic"}})
    assert cfg["data"]["train"] == {"dataset": "synthetic"}
    # dotted keys stay validated
    with pytest.raises(ValueError, match="data.trian"):
        load_config("default_synthetic", {"data.trian.kwargs.length": 3})
    with pytest.raises(ValueError, match="not a mapping"):
        load_config("default_synthetic", {"train.steps.x": 3})


def test_print_config_through_the_cli(capsys):
    import yaml

    from dac_models.train import main

    assert main(["--config", "default_synthetic", "--set", "data.train.cameras.random_pinholes.size=[192,256]",
                 "--print-config"]) == 0
    cfg = yaml.safe_load(capsys.readouterr().out)
    assert cfg["data"]["train"]["dataset"] == "synthetic" and cfg["data"]["train"]["kwargs"]
