# The data and training settings that produced icon/implicit/weights/implicit_7d.pt (ICON's
# function on the paper's 7-d feature alone; the packaged default until the silhouette
# channels; the packaged recipe is config/implicit_v4.yaml):
#   snakemake synth train_implicit --configfile config/config.yaml config/implicit_v1.yaml
synth:
  seed: 0
  shards: {train: 16, val: 1, test-fp: 0, test-nfp: 0}
  subjects_per_shard: 4
  views: 4
  size: 512
  resolution: 256
  cloth: offset      # generator version 1 data
  look: plain
train_implicit:
  steps: 6000
  batch_size: 8192
  lr: 0.001
  seed: 0
  use_body_normal: true
  silhouette: false
  domain_samples: 0
