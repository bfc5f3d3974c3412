# Issue 29, item 4: a Table-3 ablation of the experiment (exp_w3_dac.yaml): DAC without multi-resolution training (ratio 1 only).
#   for s in 0 1; do dac train --config exp_w3_no_multi_res --set seed=$s --out-dir runs/exp_w3/no_multi_res_s$s; done
base: exp_w3_dac
name: exp_w3_no_multi_res
multi_res_ratios: [1.0]
