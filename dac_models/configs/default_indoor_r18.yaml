# The shipped default model (dac_models/weights/): the DAC pipeline trained from scratch on
# synthetic perspective views only (the indoor world of dac_models.data.render: rooms and
# furniture of realistic metric size), one texture family (bricks) and one furniture family
# (sofa) held out of training.  timm ResNet-18 (from scratch, channels-last) + DAC ERP head,
# ERP height 448 (paper 1400), patch 160x224 (paper 500x700), bf16 autocast on CPU.  (560 / 200x280
# ran at 0.3-1 samples/s on the shared 2-core machine: too slow for the 80-minute budget.)
#   python -m dac_models.data.render.cache --name indoor_v1 --views 10000 --size 240 320 \
#       --vfov 45 95 --exclude-textures bricks --exclude-furniture sofa --workers 2
#   dac train --config default_indoor_r18 --out-dir runs/default_indoor_r18
#   then stage 2 (default_indoor_r18_stage2.yaml) continues from the final weights
name: default_indoor_r18
seed: 0
model:
  name: dac_small
  overrides:
    name: dac_r18_synthetic
    description: "timm ResNet-18 (from scratch) + DAC ERP head, trained on synthetic indoor views (shipped default)"
    backbone: "timm:resnet18"
    backbone_kwargs: {pretrained: false, channels_last: true}
    head_kwargs: {hidden_dim: 64, latent_dim: 32, num_latents: 16, pe_feats: 16, expansion: 2}
    erp_height: 448
    patch_size: [160, 224]
  pretrained: false
data:
  train:
    dataset: synthetic_cache
    kwargs: {root: indoor_v1, length: 5200}  # ~/.cache/dac_models/views/indoor_v1 (command above; first 5200 views)
  val:
    dataset: synthetic
    kwargs:
      length: 16
      kind: indoor
      max_pitch_deg: 30
      max_roll_deg: 10
      textures: [plain, checker, stripes, waves, tiles, planks]
      furniture: [table, chair, shelf, bed, cabinet, stairs]
    cameras: {random_pinholes: {n: 16, size: [240, 320], vfov_deg: [50, 90]}}
  num_workers: 1       # the DAC transform of the next batch runs beside the training step
transform:
  kind: dac
  train:
    erp_height: 448
    patch_size: [160, 224]
    pitch_aug_deg: 10
    roll_aug_deg: 10
    fov_align: true
    fov_margin: 1.2
    hflip: 0.5
  val: {augment: false}
multi_res_ratios: [1.0, 0.6]
loss: {name: silog, weight: 10.0}
optim:
  lr: 1.0e-3
  backbone_lr: 1.0e-3
  weight_decay: 0.05
  schedule: onecycle
  pct_start: 0.1
  div_factor: 10
  final_div_factor: 20
  grad_clip: 1.0
train:
  steps: 1300
  batch_size: 8
  accum_steps: 1
  precision: bf16
  device: cpu
  threads: 1          # 2 OpenMP threads ran 2-4x slower than 1 on the oversubscribed shared 2-core machine
  ema: {enabled: true, decay: 0.98, every: 5, eval: true}
log:
  out_dir: runs/{name}
  log_every: 10
  val_every: 200
  val_batches: 4
  val_batch_size: 4
  ckpt_every: 100
  keep_last: 2
  tensorboard: true
  progress: true
  resume: auto
