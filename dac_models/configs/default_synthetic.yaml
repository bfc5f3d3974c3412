# The previous default model (dac_small_synthetic, replaced by dac_r18_synthetic: see
# default_indoor_r18.yaml and docs/dac/default_model.md): the DAC pipeline on
# synthetic perspective views only, ERP height 280 (1/5 of the paper's 1400), patch 100x140
# (paper 500x700), small CNN (0.9 M parameters) + DAC ERP head.
#   dac train --config default_synthetic --out-dir runs/default_synthetic
#   dac export runs/default_synthetic -o dac_models/weights/dac_small_synthetic.safetensors
# (about 0.5 s per step on 2 CPU cores: ~13 minutes)
name: default_synthetic
seed: 0
model:
  name: dac_small
  overrides: {erp_height: 280, patch_size: [100, 140]}
  pretrained: false
data:
  train:
    dataset: synthetic
    kwargs: {length: 16384, kind: indoor, max_pitch_deg: 30, max_roll_deg: 10}
    # perspective cameras only (the paper trains on perspective data), varied FoV
    cameras: {random_pinholes: {n: 64, size: [96, 128], vfov_deg: [45, 90]}}
  val:
    dataset: synthetic
    kwargs: {length: 16, kind: indoor, max_pitch_deg: 30, max_roll_deg: 10}
  num_workers: 0
transform:
  kind: dac
  train:
    erp_height: 280
    patch_size: [100, 140]
    pitch_aug_deg: 10
    roll_aug_deg: 10
    fov_align: true
    fov_margin: 1.2
    hflip: 0.5
  val: {augment: false}   # keeps FoV alignment (the paper presets turn it off, as official test_mode)
multi_res_ratios: [1.0, 0.7, 0.4]
loss: {name: silog, weight: 10.0}
optim:
  lr: 1.0e-3
  backbone_lr: 1.0e-3
  weight_decay: 0.05
  schedule: onecycle
  pct_start: 0.3
  div_factor: 10
  final_div_factor: 10
  grad_clip: 1.0
train:
  steps: 1500
  batch_size: 8
  accum_steps: 1
  precision: fp32
  device: cpu
  ema: {enabled: false, decay: 0.99, every: 1, eval: true}
log:
  out_dir: runs/{name}
  log_every: 10
  val_every: 250
  val_batches: 4
  val_batch_size: 4
  ckpt_every: 250
  keep_last: 2
  tensorboard: true
  progress: true
  resume: auto
