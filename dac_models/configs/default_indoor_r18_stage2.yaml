# Stage 2 of the shipped default model: continue default_indoor_r18 (1300 steps) from its
# final weights with a second, lower one-cycle schedule, on a second view cache rendered after two
# changes to the indoor world (realistic texture-scale ranges; the optical axis sees at least 1 m).
# The two stages together saw 1300 x 8 + 1500 x 8 = 22 400 augmented views of 5200 scene seeds (the
# first 4000 seeds again in stage 2, re-drawn by the changed world: other texture scales and poses).
#   python -m dac_models.data.render.cache --name indoor_v2 --views 4000 --size 240 320 \
#       --vfov 45 95 --exclude-textures bricks --exclude-furniture sofa --workers 2
#   dac train --config default_indoor_r18_stage2 --out-dir runs/default_indoor_r18_stage2
#   dac export runs/default_indoor_r18_stage2 --ema -o dac_models/weights/dac_r18_synthetic.safetensors
base: default_indoor_r18
name: default_indoor_r18_stage2
seed: 1
model:
  init_from: runs/default_indoor_r18/checkpoints/step-00001300
data:
  train:
    dataset: synthetic_cache
    kwargs: {root: indoor_v2, length: 4000}
optim:
  lr: 5.0e-4
  backbone_lr: 5.0e-4
  pct_start: 0.05
  div_factor: 5
  final_div_factor: 20
train:
  steps: 1500
