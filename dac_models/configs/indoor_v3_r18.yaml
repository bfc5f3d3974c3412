# Issue 29: the next indoor default (to replace dac_r18_synthetic once it beats it on
# benchmarks/eval_generalisation.py).  Same network and input contract as the shipped model
# (timm ResNet-18 + DAC ERP head, ERP 448, patch 160x224: tests/test_default_model.py keeps it),
# fine-tuned from the shipped weights on world version 3 (texture periods 2 cm - 2 m per surface,
# twelve texture families of which four are held out for the benchmark, randomised light and
# exposure, ceilings 2.3-3.5 m, camera heights of people and robots, floor or ceiling in view).
# Held out of training: textures bricks, marble, dots, parquet; furniture sofa.
#   python -m dac_models.data.render.cache --name indoor_w3 --world-version 3 --views 16000 --seed 11 \
#       --size 240 320 --vfov 45 95 --exclude-textures bricks marble dots parquet --exclude-furniture sofa --workers 2
#   python -m dac_models.data.render.cache --name indoor_w3_val --world-version 3 --views 32 --seed 12 \
#       --size 240 320 --vfov 50 90 --max-pitch 20 --max-roll 5 --exclude-textures bricks marble dots parquet \
#       --exclude-furniture sofa
#   dac train --config indoor_v3_r18 --out-dir runs/indoor_v3_r18     # resumable: rerun the same command
#   dac export runs/indoor_v3_r18 --ema -o runs/indoor_v3_r18.safetensors
# Budget and plan: docs/dac/generalisation.md.
base: default_indoor_r18
name: indoor_v3_r18
seed: 3
model:
  init_from: dac_models/weights/dac_r18_synthetic.safetensors
  overrides:
    name: dac_r18_synthetic
    description: "timm ResNet-18 (from scratch) + DAC ERP head, trained on synthetic indoor views of world version 3"
data:
  train:
    dataset: synthetic_cache
    kwargs: {root: indoor_w3, length: 16000}
  val:
    dataset: synthetic_cache
    kwargs: {root: indoor_w3_val, length: 32}
  num_workers: 1
transform:
  train:
    # colour jitter a little stronger than the paper's 0.1: exposure is part of what must not matter
    color: {brightness: 0.2, contrast: 0.2, saturation: 0.15, gamma: 0.25, hue: 0.1, scale: 0.2}
optim:
  lr: 5.0e-4
  backbone_lr: 5.0e-4
  pct_start: 0.05
  div_factor: 5
  final_div_factor: 50
train:
  steps: 6000
  threads: 2
  precision: auto     # bf16 where the CPU has native bfloat16 (AMX / AVX512-BF16), else fp32: emulated bf16
                      # ran 0.47 samples/s against fp32's 5.9 on the 2-core AVX2 EPYC (2026-12-22)
  ema: {enabled: true, decay: 0.99, every: 5, eval: true}
log:
  val_every: 500
  val_batches: 8
  ckpt_every: 100      # a checkpoint every ~2-3 minutes: a killed run loses little
  keep_last: 2
