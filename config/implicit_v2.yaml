# An experiment, NOT the packaged checkpoint (it measured worse; see
# icon/implicit/weights/README.md): the normals_v1 dataset (120 training subjects x 8
# views), half of the views with perturbed bodies and predicted normals (needs
# icon/normals/weights/normals.pt):
#   snakemake synth train_implicit --configfile config/config.yaml config/implicit_v2.yaml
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
  silhouette: false
  domain_samples: 0
  robust_fraction: 0.5
