# The data and training settings that produced icon/normals/weights/normals.pt
# (G_front and G_back) and its ablation without the body prior:
#   snakemake synth train_normals --configfile config/config.yaml config/normals_v1.yaml
synth:
  seed: 0
  shards: {train: 30, val: 2, test-fp: 1, test-nfp: 1}
  subjects_per_shard: 4
  views: 8
  size: 512
  resolution: 256
  cloth: offset      # generator version 1 data
  look: plain
train_normals:
  steps: 1500
  batch_size: 8
  crop: 256
  lr: 0.001
  lr_final: 0.00005
  detail_weight: 2.0
  perturb_prob: 0.75
  seed: 0
  val_every: 100
  val_samples: 24
  noprior: true
  l1_control_steps: 600
  precision: auto
