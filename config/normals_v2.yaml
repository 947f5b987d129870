# The data and training settings that produced icon/normals/weights/normals.pt (G_front
# and G_back, version 2: cloth and photographic renders) and its ablation without the
# body prior:
#   snakemake synth train_normals --configfile config/config.yaml config/normals_v2.yaml
synth:
  seed: 0
  shards: {train: 30, val: 2, test-fp: 0, test-nfp: 0}
  subjects_per_shard: 4
  views: 8
  size: 512
  resolution: 256
  cloth: drape
  look: photo
# Fine-tuned from the version-1 networks (trained on offset layers and plain renders,
# config/normals_v1.yaml), which git keeps:
#   mkdir -p results/normals_v1 && for f in normals.pt normals_noprior.pt; do
#     git show dfa1b53:icon/normals/weights/$f > results/normals_v1/$f; done
train_normals:
  steps: 800
  batch_size: 8
  crop: 256
  lr: 0.0005
  lr_final: 0.00005
  detail_weight: 2.0
  perturb_prob: 0.75
  seed: 0
  val_every: 100
  val_samples: 24
  noprior: true
  l1_control_steps: 0
  precision: auto
  init_from: results/normals_v1
