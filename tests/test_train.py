"""Trainer: configs, one real (tiny) run, checkpoints, exact resume, EMA, bf16, data order."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from dac_models import train as T  # noqa: E402


def tiny(tmp_path, name="t", **over):
    """A seconds-long config: tiny model, 48x64 synthetic pinholes, 40x56 patches."""
    cfg = {
        "name": name,
        "seed": 3,
        "model": {"name": "dac_tiny", "overrides": {"erp_height": 112, "patch_size": [40, 56]}},
        "data": {
            "train": {"dataset": "synthetic", "kwargs": {"length": 12, "max_pitch_deg": 20},
                      "cameras": {"random_pinholes": {"n": 3, "size": [48, 64], "vfov_deg": [50, 80]}}},
            "val": {"dataset": "synthetic", "kwargs": {"length": 2}},
        },
        "transform": {"kind": "dac", "train": {"erp_height": 112, "patch_size": [40, 56]}},
        "multi_res_ratios": [1.0, 0.7],
        "optim": {"lr": 1e-3, "backbone_lr": 5e-4},
        "train": {"steps": 4, "batch_size": 2, "threads": 1},
        "log": {"out_dir": str(tmp_path / name), "log_every": 1, "val_every": 2, "val_batches": 1,
                "val_batch_size": 2, "ckpt_every": 2, "progress": False, "tensorboard": False},
    }
    return T.load_config(cfg, over)


def _csv_rows(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def weights(path):
    return T.load_checkpoint_weights(T.latest_checkpoint(path))


def test_presets_load_with_paper_settings():
    assert {"dac_indoor", "dac_outdoor", "tiny_cpu", "tiny_cpu_persp"} <= set(T.list_presets())
    ind = T.load_config("dac_indoor")
    assert ind["optim"]["lr"] == 2e-4 and ind["optim"]["backbone_lr"] == 5e-5
    assert ind["optim"]["weight_decay"] == 0.05 and ind["optim"]["grad_clip"] == 1.0
    assert ind["optim"]["schedule"] == "onecycle" and ind["train"]["batch_size"] == 48
    assert ind["train"]["steps"] == 60000 and ind["multi_res_ratios"] == [1.0, 0.7, 0.4]
    tr = ind["transform"]["train"]
    assert tr["erp_height"] == 1400 and tr["patch_size"] == [500, 700] and tr["fov_margin"] == 1.2
    assert tr["pitch_aug_deg"] == 10 and tr["roll_aug_deg"] == 10
    out = T.load_config("dac_outdoor")
    assert out["transform"]["train"]["patch_size"] == [450, 600] and out["train"]["steps"] == 80000
    assert out["transform"]["train"]["pitch_aug_deg"] == 15 and out["transform"]["train"]["roll_aug_deg"] == 5
    persp = T.load_config("tiny_cpu_persp")
    assert persp["transform"]["kind"] == "perspective" and persp["transform"]["train"]["f_cano"] > 0


def test_config_errors_and_overrides(tmp_path):
    with pytest.raises(ValueError, match="optim.lrr"):
        T.load_config({"optim": {"lrr": 1}})
    with pytest.raises(ValueError, match="unknown preset"):
        T.load_config("no_such_preset")
    with pytest.raises(ValueError, match="train.precision"):
        T.load_config(None, {"train.precision": "fp8"})
    cfg = T.load_config("tiny_cpu", {"train.steps": 7, "data.train.kwargs.length": 5})
    assert cfg["train"]["steps"] == 7 and cfg["data"]["train"]["kwargs"]["length"] == 5
    p = tmp_path / "c.yaml"
    p.write_text("base: tiny_cpu\ntrain: {steps: 9}\n")
    assert T.load_config(str(p))["train"]["steps"] == 9
    assert T.main(["--config", str(p), "--print-config"]) == 0
    assert T.main(["--config", str(p), "--set", "optim.nope=1"]) == 2


def test_data_order_is_a_function_of_seed_and_step():
    s = T.StepBatchSampler(start=3, stop=5, global_batch=8, accum=2, rank=1, world=2)
    assert list(s) == [[28, 29], [30, 31], [36, 37], [38, 39]]
    with pytest.raises(ValueError, match="divisible"):
        T.StepBatchSampler(0, 1, 6, accum=4)

    class Ds:
        def __len__(self):
            return 5

        def __getitem__(self, i):
            return i

    st = T.TrainStream(Ds(), lambda smp, rng: (smp, float(rng.uniform())), seed=11)
    epoch0 = sorted(st.dataset_index(j) for j in range(5))
    assert epoch0 == [0, 1, 2, 3, 4]
    assert [st.dataset_index(j) for j in range(10)] != [j % 5 for j in range(10)]
    assert st[7] == T.TrainStream(Ds(), st.transform, seed=11)[7]
    assert st[7] != T.TrainStream(Ds(), st.transform, seed=12)[7] or st.dataset_index(7) != 7


def test_tiny_run_logs_checkpoints_and_reloads(tmp_path):
    cfg = tiny(tmp_path)
    logs = T.train(cfg)
    out = tmp_path / "t"
    assert logs["step"] == 4 and np.isfinite(logs["loss"]) and logs["samples_per_s"] > 0
    assert {"val_silog", "val_abs_rel", "val_delta1", "val_rmse", "loss_r1", "loss_r0.7"} <= set(logs)
    rows = _csv_rows(out / "train.csv")
    assert [int(r["step"]) for r in rows] == [1, 2, 3, 4]
    assert {"loss", "lr", "grad_norm", "samples_per_s"} <= set(rows[0])
    assert [int(r["step"]) for r in _csv_rows(out / "val.csv")] == [2, 4]
    ck = T.latest_checkpoint(out)
    assert ck.name == "step-00000004"
    assert sorted(p.name for p in (out / "checkpoints").iterdir()) == ["latest", "step-00000002", "step-00000004"]
    assert {p.name for p in ck.iterdir()} == {"model.safetensors", "config.json", "train_state.pt"}
    meta = json.loads((ck / "config.json").read_text())
    assert meta["step"] == 4 and meta["model_config"]["erp_height"] == 112
    import dac_models

    model = dac_models.create_model(meta["model_config"])
    model.load_state_dict(T.load_checkpoint_weights(ck), strict=True)
    # the lr followed OneCycle: it ends far below its peak
    assert float(rows[-1]["lr"]) < 1e-3 * 0.2


def test_killed_run_resumes_to_the_same_weights(tmp_path):
    full = T.train(tiny(tmp_path, "full"))
    assert full["step"] == 4

    def kill(trainer, step, logs):
        if step == 3:  # after step 3's update, before the step-4 checkpoint
            raise KeyboardInterrupt

    cfg = tiny(tmp_path, "killed")
    with pytest.raises(KeyboardInterrupt):
        T.train(cfg, callbacks=[kill])
    assert T.latest_checkpoint(tmp_path / "killed").name == "step-00000002"
    # a half-written checkpoint directory from the crash is ignored
    (tmp_path / "killed" / "checkpoints" / ".step-00000003.tmp999").mkdir()
    res = T.train(cfg)
    assert res["step"] == 4
    a, b = weights(tmp_path / "full"), weights(tmp_path / "killed")
    assert a.keys() == b.keys()
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=1e-6, msg=k)
    rows = _csv_rows(tmp_path / "killed" / "train.csv")
    assert [int(r["step"]) for r in rows] == [1, 2, 3, 4]  # the killed run's row 3 was replaced
    full_rows = _csv_rows(tmp_path / "full" / "train.csv")
    assert abs(float(rows[-1]["loss"]) - float(full_rows[-1]["loss"])) < 1e-5


def test_resume_restores_the_ema_and_the_torch_rng(tmp_path):
    """A killed run resumed from its step-2 checkpoint ends with the same EMA weights as an
    uninterrupted run, and continues the same torch RNG stream."""
    ema = {"train.ema": {"enabled": True, "decay": 0.75, "every": 1, "eval": False}}
    draws = {}

    def draw(name):
        def cb(trainer, step, logs):
            if step == 2:  # right after the step-2 checkpoint: the state a resume restores
                draws[name] = torch.rand(4)
        return cb

    T.train(tiny(tmp_path, "full", **ema), callbacks=[draw("full")])

    def kill(trainer, step, logs):
        if step == 3:
            raise KeyboardInterrupt

    cfg = tiny(tmp_path, "killed", **ema)
    with pytest.raises(KeyboardInterrupt):
        T.train(cfg, callbacks=[kill])
    tr = T.Trainer(cfg)
    tr.load_checkpoint(T.latest_checkpoint(tmp_path / "killed"))
    # the RNG is where the uninterrupted run had it when it wrote that checkpoint
    torch.testing.assert_close(torch.rand(4), draws["full"], rtol=0, atol=0)
    res = T.train(cfg)
    assert res["step"] == 4
    a = T.load_checkpoint_weights(T.latest_checkpoint(tmp_path / "full"), ema=True)
    b = T.load_checkpoint_weights(T.latest_checkpoint(tmp_path / "killed"), ema=True)
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=1e-6, msg=k)


def test_training_does_not_draw_from_the_torch_rng(tmp_path):
    """Why resuming the torch RNG cannot change the weights today: the data order and the
    augmentations are functions of (seed, step) and the tiny model has no dropout, so a run
    whose global torch RNG is scrambled after every step ends bit-identical.  (The RNG is still
    restored, see test_resume_restores_the_ema_and_the_torch_rng, for models that use it.)"""
    T.train(tiny(tmp_path, "plain", **{"log.val_every": 0}))

    def scramble(trainer, step, logs):
        torch.manual_seed(1000 + step)

    T.train(tiny(tmp_path, "scrambled", **{"log.val_every": 0}), callbacks=[scramble])
    a, b = weights(tmp_path / "plain"), weights(tmp_path / "scrambled")
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0, msg=k)


def test_ema_bf16_and_accumulation(tmp_path):
    seen = []

    def grab(trainer, step, logs):
        seen.append({k: v.detach().clone() for k, v in trainer.raw_model.named_parameters()})

    d = 0.75  # not 0.5, where decay and 1 - decay coincide
    cfg = tiny(tmp_path, "ema", **{"train.ema": {"enabled": True, "decay": d, "every": 1, "eval": True},
                                   "train.steps": 2, "train.precision": "bf16", "train.accum_steps": 2,
                                   "log.val_every": 0})
    tr = T.Trainer(cfg, callbacks=[grab])
    init = {k: v.detach().clone() for k, v in tr.raw_model.named_parameters()}
    init_buffers = {k: v.detach().clone() for k, v in tr.raw_model.named_buffers()}
    tr.fit()
    ema = dict(tr.ema.model.named_parameters())
    for k, p0 in init.items():
        expect = d * (d * p0 + (1 - d) * seen[0][k]) + (1 - d) * seen[1][k]
        torch.testing.assert_close(ema[k], expect, rtol=1e-6, atol=1e-7)
        assert torch.isfinite(seen[1][k]).all()
    assert any(not torch.equal(init[k], seen[1][k]) for k in init)
    # buffers (BatchNorm running statistics) are copied, not averaged and not left at their start
    stats = [k for k in init_buffers if k.endswith("running_mean")]
    assert stats and all(not torch.equal(init_buffers[k], dict(tr.raw_model.named_buffers())[k]) for k in stats)
    for k, b in tr.raw_model.named_buffers():
        torch.testing.assert_close(dict(tr.ema.model.named_buffers())[k], b, rtol=0, atol=0, msg=k)
    assert (T.latest_checkpoint(tmp_path / "ema") / "ema.safetensors").is_file()
    with pytest.raises(ValueError, match="fp16"):
        T.Trainer(tiny(tmp_path, "f16", **{"train.precision": "fp16", "train.device": "cpu"}))


def test_precision_auto_follows_the_cpu(tmp_path, monkeypatch):
    """``train.precision: auto`` is bf16 exactly where the CPU computes bfloat16 natively (the rule of
    ``DepthAnyCamera(precision="auto")``), fp32 elsewhere -- both answers of the probe, on any machine."""
    from dac_models.infer import predictor

    for native, want, dtype in ((True, "bf16", torch.bfloat16), (False, "fp32", None)):
        monkeypatch.setattr(torch.ops.mkldnn, "_is_mkldnn_bf16_supported", lambda n=native: n)
        assert predictor.default_precision("cpu") == want
        tr = T.Trainer(tiny(tmp_path, f"auto_{want}", **{"train.precision": "auto", "train.device": "cpu"}))
        assert tr.precision == want and tr.amp_dtype == dtype
    assert T.load_config("indoor_v3_r18")["train"]["precision"] == "auto"


def test_perspective_baseline_trains(tmp_path):
    cfg = tiny(tmp_path, "persp", **{
        "model.name": "idisc_resnet101", "model.overrides": {"backbone": "tiny_cnn", "head_kwargs": {
            "hidden_dim": 16, "latent_dim": 16, "num_latents": 4, "pe_feats": 8, "expansion": 2, "num_heads": 1}},
        "transform.kind": "perspective", "transform.train": {"input_size": [40, 56], "f_cano": 519.0},
        "transform.val": {}, "train.steps": 1, "log.val_every": 1})
    logs = T.train(cfg)
    assert logs["step"] == 1 and np.isfinite(logs["loss"]) and np.isfinite(logs["val_abs_rel"])


def test_worker_processes_do_not_change_the_data(tmp_path):
    """Augmentation seeds come from (seed, sample counter): 2 loader workers = in-process loading."""
    over = {"train.steps": 2, "log.val_every": 0, "log.ckpt_every": 0}
    T.train(tiny(tmp_path, "w0", **over))
    T.train(tiny(tmp_path, "w2", **{**over, "data.num_workers": 2}))
    a, b = weights(tmp_path / "w0"), weights(tmp_path / "w2")
    for k in a:
        assert torch.equal(a[k], b[k]), k


def test_transform_on_device_gives_the_worker_batches(tmp_path):
    """transform.on_device: the batched DAC transform in the trainer's process gives the batches the
    per-sample transform gives in the workers (float rounding apart), and training runs on it."""
    from torch.utils.data import default_collate

    from dac_models.data.transforms import build_transform
    from dac_models.train.data import TrainStream, build_dataset

    cfg = tiny(tmp_path, "dev", **{"transform.on_device": True, "train.steps": 2, "log.val_every": 0,
                                    "log.ckpt_every": 0})
    assert cfg["transform"]["on_device"] is True
    data = build_dataset(cfg["data"]["train"], cfg["seed"])
    tf = build_transform("dac", cfg["transform"]["train"])
    worker, deferred = TrainStream(data, tf, cfg["seed"]), TrainStream(data, None, cfg["seed"])
    idx = [5, 6, 7]
    want = default_collate([worker[j] for j in idx])
    pairs = [deferred[j] for j in idx]
    got = tf.batch([s for s, _ in pairs], [r for _, r in pairs])
    for k, e in want.items():
        torch.testing.assert_close(got[k], e, atol=2e-5 if k == "image" else 0, rtol=1e-6 if k == "image" else 0,
                                   msg=k)
    logs = T.train(cfg)
    ref = T.train(tiny(tmp_path, "wrk", **{"train.steps": 2, "log.val_every": 0, "log.ckpt_every": 0}))
    assert np.isfinite(logs["loss"]) and abs(logs["loss"] - ref["loss"]) < 1e-3 * abs(ref["loss"])
    with pytest.raises(ValueError, match="transform.on_device needs transform.kind 'dac'"):
        T.train(tiny(tmp_path, "p", **{"transform.on_device": True, "transform.kind": "perspective"}))
