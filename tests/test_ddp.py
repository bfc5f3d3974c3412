"""torchrun / DDP (gloo, 2 CPU processes) equals one process on the same global batch.

Two processes with one micro-batch each and one process accumulating the same two
micro-batches (``accum_steps=2``) must reach the same parameters: the data order is a
function of (seed, step), DDP averages the gradients of the two halves and the single
process averages its two accumulated halves.  (BatchNorm running statistics are buffers,
not parameters: DDP keeps rank 0's, so they are not compared.)
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")
import torch.distributed as dist  # noqa: E402

from dac_models import train as T  # noqa: E402

pytestmark = pytest.mark.skipif(not dist.is_available(), reason="torch.distributed is not available")


def _config(out_dir, accum):
    return {
        "name": "ddp",
        "seed": 5,
        "model": {"name": "dac_tiny", "overrides": {"erp_height": 112, "patch_size": [40, 56]}},
        "data": {"train": {"dataset": "synthetic", "kwargs": {"length": 8},
                           "cameras": {"random_pinholes": {"n": 2, "size": [48, 64], "vfov_deg": [50, 80]}}}},
        "transform": {"kind": "dac", "train": {"erp_height": 112, "patch_size": [40, 56]}},
        "multi_res_ratios": [1.0, 0.7],
        "optim": {"lr": 1e-3, "backbone_lr": 1e-3},
        "train": {"steps": 2, "batch_size": 4, "accum_steps": accum, "threads": 1, "device": "cpu"},
        "log": {"out_dir": str(out_dir), "log_every": 1, "val_every": 0, "ckpt_every": 0, "progress": False,
                "tensorboard": False, "resume": False},
    }


def test_two_processes_match_one_process(tmp_path):
    import yaml

    cfg_path = tmp_path / "ddp.yaml"
    cfg_path.write_text(yaml.safe_dump(_config(tmp_path / "ddp", accum=1)))
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
           "-m", "dac_models.train", "--config", str(cfg_path)]
    res = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=240)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    meta = T.load_config(cfg_path)
    assert meta["train"]["accum_steps"] == 1
    ddp_w = T.load_checkpoint_weights(T.latest_checkpoint(tmp_path / "ddp"))
    assert '"world_size": 2' in (T.latest_checkpoint(tmp_path / "ddp") / "config.json").read_text()

    single = T.Trainer(_config(tmp_path / "single", accum=2))
    init = {k: v.detach().clone() for k, v in single.raw_model.named_parameters()}
    single.fit()
    params = dict(single.raw_model.named_parameters())
    moved = 0.0
    for k, p in params.items():
        torch.testing.assert_close(ddp_w[k], p.detach(), rtol=1e-5, atol=1e-6, msg=k)
        moved = max(moved, float((p.detach() - init[k]).abs().max()))
    assert moved > 1e-4  # training really changed the weights


def test_sampler_partitions_the_global_batch():
    """Ranks x accumulation steps cover each step's global batch exactly once."""
    for world, accum in ((1, 4), (2, 2), (4, 1)):
        ids = []
        for r in range(world):
            for mb in T.StepBatchSampler(2, 3, 8, accum=accum, rank=r, world=world):
                ids += mb
        assert sorted(ids) == list(range(16, 24))


_REDUCE = """
import sys, torch, torch.distributed as dist
from dac_models.distributed import all_reduce_mean
rank, init, out = int(sys.argv[1]), sys.argv[2], sys.argv[3]
dist.init_process_group("gloo", init_method=init, rank=rank, world_size=2)
v = torch.tensor([rank + 1.0, 10.0 * (rank + 1)])
torch.save({"mean": all_reduce_mean(v), "input_after": v}, f"{out}.{rank}")
dist.destroy_process_group()
"""


def test_all_reduce_mean_is_the_mean_over_two_ranks(tmp_path):
    """Two gloo ranks holding [1, 10] and [2, 20] both get [1.5, 15] (not the sum), inputs untouched."""
    from dac_models.distributed import all_reduce_mean

    v = torch.tensor([3.0])
    assert all_reduce_mean(v) is v  # not distributed: the value itself
    out, init = tmp_path / "r", f"file://{tmp_path / 'store'}"
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    procs = [subprocess.Popen([sys.executable, "-c", _REDUCE, str(r), init, str(out)], env=env,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) for r in (0, 1)]
    logs = [p.communicate(timeout=240)[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), logs
    for rank in (0, 1):
        got = torch.load(f"{out}.{rank}", weights_only=True)
        torch.testing.assert_close(got["mean"], torch.tensor([1.5, 15.0]))
        torch.testing.assert_close(got["input_after"], torch.tensor([rank + 1.0, 10.0 * (rank + 1)]))
