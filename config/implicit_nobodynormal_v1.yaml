# The "w/o F_n^b" ablation of the paper (icon/implicit/weights/implicit_nobodynormal.pt):
# the packaged implicit function's recipe (config/implicit_v1.yaml: same 64 subjects x 4
# views, same seed, steps and batch) with the body-normal channels of the feature zeroed.
#   snakemake synth train_implicit --configfile config/config.yaml config/implicit_nobodynormal_v1.yaml
# (the checkpoint actually packaged was trained on the 8-view shards of
# config/normals_v1.yaml, views 0, 2, 4, 6 = the same yaws, cameras, normal maps and
# occupancy samples; see icon/implicit/weights/README.md for that command)
synth:
  seed: 0
  shards: {train: 16, val: 1, test-fp: 0, test-nfp: 0}
  subjects_per_shard: 4
  views: 4
  size: 512
  resolution: 256
train_implicit:
  steps: 6000
  batch_size: 8192
  lr: 0.001
  seed: 0
  use_body_normal: false
