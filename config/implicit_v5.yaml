# The data and training settings that produced icon/implicit/weights/implicit.pt (version
# 5: the recipe of implicit_v4.yaml on the cloth data of config/normals_v2.yaml):
#   snakemake synth train_implicit --configfile config/config.yaml config/implicit_v5.yaml
synth:
  seed: 0
  shards: {train: 30, val: 2, test-fp: 0, test-nfp: 0}
  subjects_per_shard: 4
  views: 8
  size: 512
  resolution: 256
  cloth: drape
  look: photo
train_implicit:
  steps: 8000
  batch_size: 8192
  lr: 0.001
  seed: 0
  use_body_normal: true
  silhouette: true
  domain_samples: 4096
