# The data and training settings that produced icon/normals/weights/normals.pt (G_front
# and G_back, version 2: cloth and photographic renders):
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
# G_front / G_back fine-tuned from version 1 (offset layers and plain renders,
# config/normals_v1.yaml; 400 steps: without bf16 a step of both variants costs ~10 s on
# this project's CPUs, so the no-prior ablation stays version 1). Git keeps version 1:
#   mkdir -p results/normals_v1 && for f in normals.pt normals_noprior.pt; do
#     git show dfa1b53:icon/normals/weights/$f > results/normals_v1/$f; done
train_normals:
  steps: 400
  batch_size: 8
  crop: 256
  lr: 0.0005
  lr_final: 0.00005
  detail_weight: 2.0
  perturb_prob: 0.75
  seed: 0
  val_every: 100
  val_samples: 24
  noprior: false      # the ablation without the body prior stays version 1
  l1_control_steps: 0
  precision: auto
  init_from: results/normals_v1
