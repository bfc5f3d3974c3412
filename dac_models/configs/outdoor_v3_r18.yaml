# Issue 29, item 3: the outdoor default dac_outdoor_synthetic.  The shipped indoor network (same contract:
# ResNet-18 + DAC ERP head, ERP 448, patch 160x224) fine-tuned on the street world of world version 3
# (roads, sidewalks, buildings, cars, poles, trees; sky invalid like lidar; depth cap 80 m) through
# perspective pinholes only (vertical FoV 40-70 deg, pitch +-10, roll +-5, camera heights of car
# roofs, people and robots).  Zero-shot test: the KITTI-360 Mei fisheye and a 360 deg street panorama
# (benchmarks/eval_generalisation.py --sets outdoor_pinhole outdoor_mei outdoor_erp360).
#   python -m dac_models.data.render.cache --name street_w3 --kind outdoor --world-version 3 --views 8000 \
#       --seed 21 --size 240 320 --vfov 40 70 --max-pitch 10 --max-roll 5 \
#       --exclude-textures bricks marble dots parquet --workers 2
#   python -m dac_models.data.render.cache --name street_w3_val --kind outdoor --world-version 3 --views 32 \
#       --seed 22 --size 240 320 --vfov 40 70 --max-pitch 10 --max-roll 5 --exclude-textures bricks marble dots parquet
#   dac train --config outdoor_v3_r18 --out-dir runs/outdoor_v3_r18
#   dac export runs/outdoor_v3_r18 --ema -o runs/dac_outdoor_synthetic.safetensors
base: indoor_v3_r18
name: outdoor_v3_r18
seed: 4
model:
  # the shipped indoor default as start point: the plan was the indoor_v3_r18 export, but streets share little with
  # rooms beyond low-level features, and starting from shipped weights lets this run go first and stand alone
  init_from: dac_models/weights/dac_r18_synthetic.safetensors
  overrides:
    name: dac_outdoor_synthetic
    description: "timm ResNet-18 + DAC ERP head, trained on synthetic street views of world version 3 (outdoor default)"
data:
  train:
    dataset: synthetic_cache
    kwargs: {root: street_w3, length: 8000}
  val:
    dataset: synthetic_cache
    kwargs: {root: street_w3_val, length: 32}
transform:
  train:
    pitch_aug_deg: 10
    roll_aug_deg: 5
train:
  steps: 3000
