# The data and training settings that produced icon/normals/weights/normals_noprior.pt,
# version 2 (the image-only pair: the refinement loop's targets, refine.loop_normals
# noprior): G_front / G_back version 4 (normals.pt, with the body input) made image-only by
# dropping the stem's weights on the body channels (noprior_from_prior), then fine-tuned
# without any body on the cloth and photographic renders of config/normals_v2.yaml:
#   mkdir -p results/normals_v4 && git show 7802f5c:icon/normals/weights/normals.pt \
#     > results/normals_v4/normals.pt
#   snakemake synth train_normals --configfile config/config.yaml config/normals_noprior_v2.yaml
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
  steps: 600
  batch_size: 8
  crop: 256
  lr: 0.0005
  lr_final: 0.00005
  detail_weight: 2.0
  pattern_prob: 0.5
  leak_weight: 10.0
  seed: 0
  val_every: 200
  val_samples: 24
  prior: false
  noprior: true
  noprior_from_prior: true
  l1_control_steps: 0
  precision: auto
  init_from: results/normals_v4
