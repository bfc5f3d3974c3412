# Issue 29, item 4: a Table-3 ablation of the experiment (exp_w3_dac.yaml): DAC without pitch augmentation (the paper's +-10 deg).
#   for s in 0 1; do dac train --config exp_w3_no_pitch_aug --set seed=$s --out-dir runs/exp_w3/no_pitch_aug_s$s; done
base: exp_w3_dac
name: exp_w3_no_pitch_aug
transform:
  train: {pitch_aug_deg: 0}
