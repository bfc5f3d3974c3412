# Issue 29, item 4: the paper's experiment again (docs/dac/experiment.md), on world version 3.
# One row of it: the full DAC pipeline.  The rows share the data, the network size and the steps:
#   exp_w3_dac (this file), exp_w3_persp (Metric3D-style baseline), and the four Table-3 ablations
#   exp_w3_no_pitch_aware, exp_w3_no_pitch_aug, exp_w3_no_fov_align, exp_w3_no_multi_res.
# dac_small (a small CNN + DAC ERP head, 0.9 M parameters) at ERP 280 / patch 100x140, 96x128 pinholes.
#   python -m dac_models.data.render.cache --name exp_w3 --world-version 3 --views 8000 --seed 31 \
#       --size 96 128 --vfov 45 90 --exclude-textures bricks marble dots parquet --exclude-furniture sofa --workers 2
#   python -m dac_models.data.render.cache --name exp_w3_val --world-version 3 --views 16 --seed 32 \
#       --size 96 128 --vfov 45 90 --exclude-textures bricks marble dots parquet --exclude-furniture sofa
#   for s in 0 1 2; do dac train --config exp_w3_dac --set seed=$s --out-dir runs/exp_w3/dac_s$s; done
name: exp_w3_dac
seed: 0
model:
  name: dac_small
  overrides: {erp_height: 280, patch_size: [100, 140]}
  pretrained: false
data:
  train:
    dataset: synthetic_cache
    kwargs: {root: exp_w3, length: 8000}
  val:
    dataset: synthetic_cache
    kwargs: {root: exp_w3_val, length: 16}
  num_workers: 0
transform:
  kind: dac
  train:
    erp_height: 280
    patch_size: [100, 140]
    pitch_aware: true
    pitch_aug_deg: 10
    roll_aug_deg: 10
    fov_align: true
    fov_margin: 1.2
    hflip: 0.5
  val: {augment: false}
multi_res_ratios: [1.0, 0.7, 0.4]
loss: {name: silog, weight: 10.0}
optim:
  lr: 1.0e-3
  backbone_lr: 1.0e-3
  weight_decay: 0.05
  schedule: onecycle
  pct_start: 0.2
  div_factor: 10
  final_div_factor: 20
  grad_clip: 1.0
train:
  steps: 1200
  batch_size: 8
  accum_steps: 1
  precision: fp32
  device: cpu
  threads: 2
  ema: {enabled: false, decay: 0.98, every: 5, eval: true}   # off: every row, the baseline included, is scored with its last weights
log:
  out_dir: runs/{name}
  log_every: 20
  val_every: 400
  val_batches: 4
  val_batch_size: 4
  ckpt_every: 200
  keep_last: 2
  tensorboard: true
  progress: true
  resume: auto
