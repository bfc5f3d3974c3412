name: exp_w3_no_multi_res
seed: 1
model:
  name: dac_small
  overrides:
    erp_height: 280
    patch_size:
    - 100
    - 140
  pretrained: false
  init_from: null
data:
  train:
    dataset: synthetic_cache
    kwargs:
      root: exp_w3
      length: 8000
  val:
    dataset: synthetic_cache
    kwargs:
      root: exp_w3_val
      length: 16
  num_workers: 0
  mp_context: spawn
transform:
  kind: dac
  train:
    erp_height: 280
    patch_size:
    - 100
    - 140
    pitch_aware: true
    pitch_aug_deg: 10
    roll_aug_deg: 10
    fov_align: true
    fov_margin: 1.2
    hflip: 0.5
  val:
    augment: false
  on_device: false
multi_res_ratios:
- 1.0
loss:
  name: silog
  weight: 10.0
optim:
  lr: 0.001
  backbone_lr: 0.001
  weight_decay: 0.05
  betas:
  - 0.9
  - 0.999
  schedule: onecycle
  pct_start: 0.2
  div_factor: 10
  final_div_factor: 20
  cycle_momentum: true
  base_momentum: 0.85
  max_momentum: 0.95
  grad_clip: 1.0
train:
  steps: 1200
  batch_size: 8
  accum_steps: 1
  precision: fp32
  device: cpu
  sync_bn: false
  threads: 2
  ema:
    enabled: false
    decay: 0.98
    every: 5
    eval: true
log:
  out_dir: runs/exp_w3/no_multi_res_s1
  log_every: 20
  val_every: 400
  val_batches: 4
  val_batch_size: 4
  ckpt_every: 200
  keep_last: 2
  tensorboard: true
  progress: true
  resume: auto
