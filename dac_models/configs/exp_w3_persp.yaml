# Issue 29, item 4: the Metric3D-style perspective baseline row of the experiment (exp_w3_dac.yaml):
# the same data, backbone and steps; the image letterboxed into a 100x140 input, labels at the
# canonical focal (519 px at 500x700 scaled to 103.8 px), planar iDisc head.
#   for s in 0 1 2; do dac train --config exp_w3_persp --set seed=$s --out-dir runs/exp_w3/persp_s$s; done
#   python benchmarks/eval_generalisation.py --weights runs/exp_w3/persp_s0 --perspective ...  (no EMA in these rows)
base: exp_w3_dac
name: exp_w3_persp
model:
  name: idisc_resnet101
  overrides:   # dac_small's backbone and head sizes, with the planar head (image-coordinate PE)
    backbone: tiny_cnn
    backbone_kwargs: {widths: [32, 64, 96, 128]}
    head_kwargs: {hidden_dim: 64, latent_dim: 32, num_latents: 16, pe_feats: 16, expansion: 2}
    erp_height: 280
    patch_size: [100, 140]
transform:
  kind: perspective
  train: {input_size: [100, 140], f_cano: 103.8, hflip: 0.5, depth_kind: range}
  val: {augment: false}
multi_res_ratios: [1.0]
