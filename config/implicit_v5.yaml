# The data and training settings that produced icon/implicit/weights/implicit.pt (version
# 5: implicit_v4.yaml's function fine-tuned on the cloth data of config/normals_v2.yaml):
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
# Fine-tuned from the version-4 function (offset-layer data, config/implicit_v4.yaml),
# which git keeps: git show a32b0f5:icon/implicit/weights/implicit.pt > results/implicit_v4.pt
train_implicit:
  steps: 2000
  batch_size: 8192
  lr: 0.0005
  lr_final: 0.00005
  seed: 0
  use_body_normal: true
  silhouette: true
  domain_samples: 4096
  init_from: results/implicit_v4.pt
