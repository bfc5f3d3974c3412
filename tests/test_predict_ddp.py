"""``torchrun --nproc_per_node 2 -m dac_models predict`` writes exactly the files of one process.

Images are split between the two processes (image ``i`` to rank ``i % 2``), and so are the
frames of a video; rank 0 gathers the depth maps for the preview video and the frame list
for ``meta.json``.  Both runs use one thread per process so the network's arithmetic is the same.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
cv2 = pytest.importorskip("cv2")
import torch.distributed as dist  # noqa: E402

import camgeo  # noqa: E402
import dac_models  # noqa: E402
from dac_models import infer  # noqa: E402
from dac_models.data.io import write_rgb  # noqa: E402
from dac_models.data.render import render_view  # noqa: E402

pytestmark = pytest.mark.skipif(not dist.is_available(), reason="torch.distributed is not available")
CAM = camgeo.Pinhole(width=64, height=48, fx=45, fy=45, cx=31.5, cy=23.5)


def _frames_of(path):
    cap = cv2.VideoCapture(str(path))
    out = []
    while True:
        ok, f = cap.read()
        if not ok:
            return out
        out.append(f)


def test_two_processes_write_what_one_process_writes(tmp_path):
    torch.manual_seed(0)
    weights = infer.save_model(dac_models.create_model("dac_tiny"), tmp_path / "w" / "tiny.safetensors")
    camgeo.save_camera(CAM, tmp_path / "cam.json")
    frames = [render_view(CAM, seed=40 + i).image for i in range(5)]
    for i, f in enumerate(frames):
        write_rgb(tmp_path / "imgs" / f"im{i}.png", f)
    vw = cv2.VideoWriter(str(tmp_path / "clip.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 10, (64, 48))
    assert vw.isOpened()
    for f in frames:
        vw.write(np.ascontiguousarray(f[..., ::-1]))
    vw.release()
    args = ["predict", str(tmp_path / "imgs"), str(tmp_path / "clip.avi"), "--camera", str(tmp_path / "cam.json"),
            "--weights", str(weights), "--ply-every", "2", "--no-progress", "--device", "cpu"]
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "PYTHONUNBUFFERED": "1"}
    one = subprocess.run([sys.executable, "-m", "dac_models", *args, "-o", str(tmp_path / "one")], env=env,
                         capture_output=True, text=True, timeout=300)
    assert one.returncode == 0, one.stderr[-3000:]
    two = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                          "-m", "dac_models", *args, "-o", str(tmp_path / "two")], env=env, capture_output=True,
                         text=True, timeout=300)
    assert two.returncode == 0, two.stdout[-3000:] + two.stderr[-3000:]
    assert "with 2 processes" in two.stdout and two.stdout.count("dac predict: wrote") == 1
    a, b = tmp_path / "one", tmp_path / "two"
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    kinds = {p.suffix for p in files}
    assert {".png", ".npy", ".ply", ".json"} <= kinds and len([p for p in files if p.parent.name == "depth"]) == 5
    for rel in files:
        if rel == Path("clip/meta.json"):
            ma, mb = (json.loads((d / rel).read_text()) for d in (a, b))
            assert (ma.pop("processes"), mb.pop("processes")) == (1, 2)
            assert ma == mb and ma["frames"] == 5
        elif rel.parent.name == "clip" and rel.name.startswith("preview"):
            fa, fb = _frames_of(a / rel), _frames_of(b / rel)
            assert len(fa) == len(fb) == 5
            for x, y in zip(fa, fb):
                np.testing.assert_array_equal(x, y)
        else:
            assert (a / rel).read_bytes() == (b / rel).read_bytes(), str(rel)


EVAL_SCRIPT = '''
import json, sys
import numpy as np, torch, camgeo, dac_models
from dac_models.data import Sample
from dac_models.distributed import cleanup, current, init_distributed
from dac_models.evaluate import evaluate
from dac_models.infer import DepthAnyCamera

init_distributed("cpu")
cam = camgeo.Pinhole(width=40, height=30, fx=30, fy=30, cx=19.5, cy=14.5)
samples = []
for i in range(5):  # odd on purpose: the two shards differ in size
    rng = np.random.default_rng(i)
    depth = rng.uniform(0.5, 6.0, (30, 40)).astype(np.float32)
    samples.append(Sample(image=rng.integers(0, 255, (30, 40, 3), dtype=np.uint8), depth=depth, depth_kind="range",
                          valid=depth > 1.0, camera=cam, dataset="toy", depth_cap=10.0))
torch.manual_seed(0)
dac = DepthAnyCamera(dac_models.create_model("dac_tiny"), device="cpu")
rep = evaluate(dac, samples, keep_per_image=True, aggregation=2)
if current().is_main:
    json.dump(rep.to_dict(), open(sys.argv[1], "w"))
cleanup()
'''


def test_sharded_evaluation_equals_one_process(tmp_path):
    script = tmp_path / "eval_shards.py"
    script.write_text(EVAL_SCRIPT)
    env = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    one = subprocess.run([sys.executable, str(script), str(tmp_path / "one.json")], env=env, capture_output=True,
                         text=True, timeout=300)
    assert one.returncode == 0, one.stderr[-3000:]
    two = subprocess.run([sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
                          str(script), str(tmp_path / "two.json")], env=env, capture_output=True, text=True, timeout=300)
    assert two.returncode == 0, two.stdout[-3000:] + two.stderr[-3000:]
    a, b = (json.loads((tmp_path / f).read_text()) for f in ("one.json", "two.json"))
    assert a["counts"]["n_images"] == 5 and len(a["per_image"]) == 5
    assert [r["index"] for r in b["per_image"]] == list(range(5))
    assert a == b  # metrics, counts, per-image rows: identical, in view order
