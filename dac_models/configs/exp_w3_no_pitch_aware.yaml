# Issue 29, item 4: a Table-3 ablation of the experiment (exp_w3_dac.yaml): DAC without pitch-aware ERP conversion (every patch at latitude 0, whatever the camera's pitch).
#   for s in 0 1; do dac train --config exp_w3_no_pitch_aware --set seed=$s --out-dir runs/exp_w3/no_pitch_aware_s$s; done
base: exp_w3_dac
name: exp_w3_no_pitch_aware
transform:
  train: {pitch_aware: false}
