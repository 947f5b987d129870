# The data and training settings that produced icon/normals/weights/normals.pt (G_front
# and G_back, version 4: version 3 fine-tuned with the pattern leak loss):
#   mkdir -p results/normals_v3 && git show db0bf11:icon/normals/weights/normals.pt \
#     > results/normals_v3/normals.pt
#   snakemake synth train_normals --configfile config/config.yaml config/normals_v4.yaml
# The data are the first 6 train shards and the first val shard of version 2's (the same
# generator and seed; config/normals_v2.yaml), with their fitted bodies (rule
# fitted_bodies). Half the training crops get an albedo pattern painted over the person
# (pattern_prob, icon.normals.data.paint_pattern), and on those the leak loss (leak_weight:
# the squared distance between the prediction and the network's own prediction for the
# same crop without the pattern) teaches G_front / G_back not to read a print as folds.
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
  pattern_prob: 0.5
  leak_weight: 10.0
  seed: 0
  val_every: 200
  val_samples: 24
  noprior: false      # the image-only pair takes no body: unchanged
  l1_control_steps: 0
  precision: auto
  init_from: results/normals_v3
