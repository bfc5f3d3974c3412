name: default_indoor_r18_stage3
seed: 2
model:
  name: dac_small
  overrides:
    name: dac_r18_synthetic
    description: timm ResNet-18 (from scratch) + DAC ERP head, trained on synthetic
      indoor views (shipped default)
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
  init_from: runs/dac_r18_synthetic_stage2.safetensors
data:
  train:
    dataset: synthetic_cache
    kwargs:
      root: indoor_v3
      length: 12000
  val:
    dataset: synthetic
    kwargs:
      length: 16
      kind: indoor
      max_pitch_deg: 30
      max_roll_deg: 10
      textures:
      - plain
      - checker
      - stripes
      - waves
      - tiles
      - planks
      furniture:
      - table
      - chair
      - shelf
      - bed
      - cabinet
      - stairs
    cameras:
      random_pinholes:
        n: 16
        size:
        - 240
        - 320
        vfov_deg:
        - 50
        - 90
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
  val:
    augment: false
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
  pct_start: 0.04
  div_factor: 5
  final_div_factor: 50
  cycle_momentum: true
  base_momentum: 0.85
  max_momentum: 0.95
  grad_clip: 1.0
train:
  steps: 5200
  batch_size: 8
  accum_steps: 1
  precision: bf16
  device: cpu
  sync_bn: false
  threads: 2
  ema:
    enabled: true
    decay: 0.99
    every: 5
    eval: true
log:
  out_dir: /work/runs/default_indoor_r18_stage3
  log_every: 10
  val_every: 400
  val_batches: 4
  val_batch_size: 4
  ckpt_every: 100
  keep_last: 2
  tensorboard: true
  progress: true
  resume: auto
