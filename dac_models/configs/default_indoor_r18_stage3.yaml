# Stage 3 of the shipped default model: continue from the stage-2 weights (the EMA weights shipped
# before this stage, dac_r18_synthetic.safetensors at commit 1d88fcd) on a third view cache of
# 12 000 NEW scene seeds (base seed 7; the test sets' seeds 1001-1006 are disjoint, which
# benchmarks/eval_default_model.py checks), with 2 OpenMP threads on a quiet machine.
#   python -m dac_models.data.render.cache --name indoor_v3 --views 12000 --seed 7 --size 240 320 \
#       --vfov 45 95 --exclude-textures bricks --exclude-furniture sofa --workers 2
#   dac train --config default_indoor_r18_stage3 --out-dir runs/default_indoor_r18_stage3
#   dac export runs/default_indoor_r18_stage3 --ema -o dac_models/weights/dac_r18_synthetic.safetensors
# (init_from names the stage-2 weights file; keep a copy of it outside the repo to rerun this stage.)
base: default_indoor_r18
name: default_indoor_r18_stage3
seed: 2
model:
  init_from: runs/dac_r18_synthetic_stage2.safetensors
data:
  train:
    dataset: synthetic_cache
    kwargs: {root: indoor_v3, length: 12000}
optim:
  lr: 5.0e-4
  backbone_lr: 5.0e-4
  pct_start: 0.04
  div_factor: 5
  final_div_factor: 50
train:
  steps: 5200
  threads: 2
  ema: {enabled: true, decay: 0.99, every: 5, eval: true}
log:
  val_every: 400
