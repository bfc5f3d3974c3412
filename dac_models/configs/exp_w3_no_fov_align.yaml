# Issue 29, item 4: a Table-3 ablation of the experiment (exp_w3_dac.yaml): DAC without FoV alignment.
#   for s in 0 1; do dac train --config exp_w3_no_fov_align --set seed=$s --out-dir runs/exp_w3/no_fov_align_s$s; done
base: exp_w3_dac
name: exp_w3_no_fov_align
transform:
  train: {fov_align: false}
