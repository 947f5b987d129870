# The data and training settings that produced icon/implicit/weights/implicit.pt (ICON's
# 7-d feature plus the two silhouette channels, and training points drawn where
# reconstruction queries the function; see icon/implicit/weights/README.md):
#   snakemake synth train_implicit --configfile config/config.yaml config/implicit_v4.yaml
# The synth section is the normals dataset's (config/normals_v1.yaml): 120 training
# subjects x 8 views.
synth:
  seed: 0
  shards: {train: 30, val: 2, test-fp: 1, test-nfp: 1}
  subjects_per_shard: 4
  views: 8
  size: 512
  resolution: 256
  cloth: offset      # generator version 1 data
  look: plain
train_implicit:
  steps: 8000
  batch_size: 8192
  lr: 0.001
  seed: 0
  use_body_normal: true
  silhouette: true
  domain_samples: 4096
