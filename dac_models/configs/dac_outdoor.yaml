# DAC outdoor, ResNet-101 (official configs/train/ddad+lyft/ddad+lyft_dac_r101.json):
# DDAD + LYFT (perspective), ERP height 1400, patch 450x600, pitch +-15 deg, roll +-5 deg,
# FoV alignment (1.2 margin), multi-resolution 1 / 0.7 / 0.4, AdamW lr 2e-4 (backbone 5e-5),
# weight decay 0.05, OneCycle, clip 1.0, batch 48, 80k iterations. The official outdoor
# models use the planar iDisc head on ERP patches (dac_resnet101.outdoor).
base: dac_indoor
name: dac_outdoor
model:
  name: dac_resnet101.outdoor
  overrides: {}
  pretrained: true
data:
  train:
    - {dataset: ddad, kwargs: {root: datasets/ddad}}
    - {dataset: lyft, kwargs: {root: datasets/lyft}}
  val: {dataset: ddad, kwargs: {root: datasets/ddad_val}}
transform:
  train:
    patch_size: [450, 600]
    pitch_aug_deg: 15
    roll_aug_deg: 5
train:
  steps: 80000
