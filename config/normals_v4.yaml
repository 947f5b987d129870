# The data and training settings that produced icon/normals/weights/normals.pt (G_front
# and G_back, version 4: version 3 fine-tuned with albedo patterns painted over the
# person, so that print, stripe and check edges are not read as folds):
#   snakemake synth train_normals --configfile config/config.yaml config/normals_v4.yaml
synth:
  seed: 0
  shards: {train: 16, val: 2, test-fp: 0, test-nfp: 0}  # the first 16 of version 2's 30
  subjects_per_shard: 4
  views: 8
  size: 512
  resolution: 256
  cloth: drape
  look: photo
# G_front / G_back fine-tuned from version 3 (the same recipe: fitted and fattened bodies)
# with half of the training crops given an albedo pattern over the person
# (icon.normals.data.paint_pattern). Git keeps version 3:
#   mkdir -p results/normals_v3 && git show 4acfb34:icon/normals/weights/normals.pt \
#     > results/normals_v3/normals.pt
train_normals:
  steps: 400
  batch_size: 8
  crop: 256
  lr: 0.0005
  lr_final: 0.00005
  detail_weight: 2.0
  perturb_prob: 0.75
  fitted_prob: 0.67
  fill_prob: 0.75
  pattern_prob: 0.5
  seed: 0
  val_every: 100
  val_samples: 24
  noprior: false      # the image-only pair takes no body: unchanged
  l1_control_steps: 0
  precision: auto
  init_from: results/normals_v3
