# G_front / G_back version 6 (the packaged icon/normals/weights/normals.pt): version 5
# (config/normals_v5.yaml) fine-tuned 1200 more steps with the same inputs on all of
# version 2's data (30 train + 2 val shards) and their fitted bodies (rule fitted_bodies,
# today's fit):
#   mkdir -p results/normals_v5 && git show eed2d4d:icon/normals/weights/normals.pt \
#     > results/normals_v5/normals.pt
#   snakemake synth train_normals --configfile config/config.yaml config/normals_v6.yaml
synth:
  seed: 0
  shards: {train: 30, val: 2, test-fp: 0, test-nfp: 0}
  subjects_per_shard: 4
  views: 8
  size: 512
  resolution: 256
  cloth: drape
  look: photo
train_normals:
  steps: 1200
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
  val_every: 300
  val_samples: 24
  noprior: false      # the image-only pair takes no body: unchanged
  l1_control_steps: 0
  precision: auto
  init_from: results/normals_v5
