name: indoor_v3_r18
seed: 3
model:
  name: dac_small
  overrides:
    name: dac_r18_synthetic
    description: timm ResNet-18 (from scratch) + DAC ERP head, trained on synthetic
      indoor views of world version 3
    backbone: timm:resnet18
    backbone_kwargs:
      pretrained: false
      channels_last: true
    head_kwargs:
      hidden_dim: 64
      latent_dim: 32
      num_latents: 16
      pe_feats: 16
      expansion: 2
    erp_height: 448
    patch_size:
    - 160
    - 224
  pretrained: false
  init_from: dac_models/weights/dac_r18_synthetic.safetensors
data:
  train:
    dataset: synthetic_cache
    kwargs:
      root: indoor_w3
      length: 16000
  val:
    dataset: synthetic_cache
    kwargs:
      root: indoor_w3_val
      length: 32
  num_workers: 1
  mp_context: spawn
transform:
  kind: dac
  train:
    erp_height: 448
    patch_size:
    - 160
    - 224
    pitch_aug_deg: 10
    roll_aug_deg: 10
    fov_align: true
    fov_margin: 1.2
    hflip: 0.5
    color:
      brightness: 0.2
      contrast: 0.2
      saturation: 0.15
      gamma: 0.25
      hue: 0.1
      scale: 0.2
  val:
    augment: false
  on_device: false
multi_res_ratios:
- 1.0
- 0.6
loss:
  name: silog
  weight: 10.0
optim:
  lr: 0.0005
  backbone_lr: 0.0005
  weight_decay: 0.05
  betas:
  - 0.9
  - 0.999
  schedule: onecycle
  pct_start: 0.05
  div_factor: 5
  final_div_factor: 50
  cycle_momentum: true
  base_momentum: 0.85
  max_momentum: 0.95
  grad_clip: 1.0
train:
  steps: 4000
  batch_size: 8
  accum_steps: 1
  precision: auto
  device: cpu
  sync_bn: false
  threads: 2
  ema:
    enabled: true
    decay: 0.99
    every: 5
    eval: true
log:
  out_dir: runs/indoor_v3_r18
  log_every: 10
  val_every: 500
  val_batches: 8
  val_batch_size: 4
  ckpt_every: 100
  keep_last: 2
  tensorboard: true
  progress: true
  resume: auto
