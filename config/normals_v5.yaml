# G_front / G_back version 5 (git show eed2d4d:icon/normals/weights/normals.pt; the packaged
# version 6 continues it, config/normals_v6.yaml): version 4 fine-tuned on the bodies
# today's fit makes, with perturbed bodies of another build (reshape_prob):
#   mkdir -p results/normals_v4 && git show 7802f5c:icon/normals/weights/normals.pt \
#     > results/normals_v4/normals.pt
#   snakemake synth train_normals --configfile config/config.yaml config/normals_v5.yaml
# The data are version 4's (the first 6 train shards and the first val shard of version
# 2's, with their fitted bodies, rule fitted_bodies). Every perturbed body (a quarter of
# the inputs) gets a redrawn gender, muscle and weight (icon.normals.data.load_samples), so
# that the relief of chest, belly and buttocks has to come from the image, not from the
# body under it.
synth:
  seed: 0
  shards: {train: 6, val: 1, test-fp: 0, test-nfp: 0}
  subjects_per_shard: 4
  views: 8
  size: 512
  resolution: 256
  cloth: drape
  look: photo
train_normals:
  steps: 600
  batch_size: 8
  crop: 256
  lr: 0.0003
  lr_final: 0.00003
  detail_weight: 2.0
  perturb_prob: 0.75
  fitted_prob: 0.67
  fill_prob: 0.75
  reshape_prob: 1.0
  pattern_prob: 0.5
  leak_weight: 10.0
  seed: 0
  val_every: 200
  val_samples: 24
  noprior: false      # the image-only pair takes no body: unchanged
  l1_control_steps: 0
  precision: auto
  init_from: results/normals_v4
