# The "w/o F_n^b" ablation of the paper (icon/implicit/weights/implicit_nobodynormal.pt):
# the packaged implicit function's recipe (config/implicit_v4.yaml: same 120 subjects x 8
# views, seed, steps, batch, silhouette channels and domain samples) with the body-normal
# channels of the feature zeroed. Its output goes to results/train/implicit like the main
# recipe's, so move that one away first (a checkpoint of other settings is refused, not
# resumed):
#   snakemake synth train_implicit --configfile config/config.yaml config/implicit_nobodynormal_v4.yaml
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
  use_body_normal: false
  silhouette: true
  domain_samples: 4096
