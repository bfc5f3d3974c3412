"""Training samples per second of candidate DAC networks on this machine (forward + backward + step).

Usage:  python benchmarks/bench_train_step.py [--patch 200 280] [--batch 8] [--steps 4] [--threads 2]
        [--backbones resnet18 resnet34 efficientnet_b0 convnext_nano]

Each row builds ``timm:<backbone>`` (from scratch) + the DAC ERP head (hidden 128, 32 queries),
and times ``--steps`` AdamW steps on random ERP patches of the given size after one warm-up
step, in fp32 and in bf16 autocast, each with NCHW and channels-last weights.  The data
pipeline is not included (the view cache + DAC transform run beside it in training).
"""

from __future__ import annotations

import argparse
import time


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--patch", type=int, nargs=2, default=(200, 280))
    ap.add_argument("--batch", type=int, default=8)
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--backbones", nargs="+", default=["resnet18", "resnet34", "efficientnet_b0", "convnext_nano"])
    ap.add_argument("--modes", nargs="+", default=["fp32", "bf16", "bf16+cl"])
    args = ap.parse_args(argv)
    import contextlib

    import torch

    import dac_models

    torch.set_num_threads(args.threads)
    h, w = args.patch
    print(f"patch {h}x{w}, batch {args.batch}, {args.threads} threads; samples/s (higher is better)")
    print(f"{'backbone':<18}{'params':>9}" + "".join(f"{m:>10}" for m in args.modes))
    for bb in args.backbones:
        row, n_params = [], 0
        for mode in args.modes:
            torch.manual_seed(0)
            model = dac_models.create_model(
                "dac_small", backbone=f"timm:{bb}", backbone_kwargs={"pretrained": False, "channels_last": "cl" in mode},
                head_kwargs=dict(hidden_dim=128, latent_dim=64, num_latents=32, pe_feats=16, expansion=2),
                erp_height=560, patch_size=(h, w))
            n_params = sum(p.numel() for p in model.parameters())
            opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
            x = torch.randn(args.batch, 3, h, w)
            lonlat = torch.randn(args.batch, 2, h, w)
            mask = torch.ones(args.batch, 1, h, w, dtype=torch.bool)
            amp = (torch.autocast("cpu", dtype=torch.bfloat16) if "bf16" in mode else contextlib.nullcontext())
            times = []
            for k in range(args.steps + 1):
                t0 = time.perf_counter()
                with amp:
                    out = model(x, lonlat=lonlat, mask=mask)["depth"]
                loss = out.float().mean()
                opt.zero_grad()
                loss.backward()
                opt.step()
                if k:
                    times.append(time.perf_counter() - t0)
            row.append(args.batch / (sum(times) / len(times)))
        print(f"{bb:<18}{n_params / 1e6:>8.1f}M" + "".join(f"{v:>10.2f}" for v in row), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
