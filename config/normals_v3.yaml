# The data and training settings that produced icon/normals/weights/normals.pt (G_front
# and G_back, version 3: version 2 fine-tuned with the pipeline's fitted bodies as input):
#   snakemake synth train_normals --configfile config/config.yaml config/normals_v3.yaml
synth:
  seed: 0
  shards: {train: 30, val: 2, test-fp: 0, test-nfp: 0}
  subjects_per_shard: 4
  views: 8
  size: 512
  resolution: 256
  cloth: drape
  look: photo
# G_front / G_back fine-tuned from version 2 on the bodies inference gives them. Of the
# perturbed-body inputs (perturb_prob), fitted_prob are the body the pipeline itself fits to
# the sample (rule fitted_bodies: MediaPipe's mask and landmarks, the workflow's hps fit;
# icon.normals.fitted), the rest the paper's perturbation, fattened into the clothes with
# probability fill_prob (icon.body.perturb.fill_clothes). Validation uses the fitted bodies.
# The data are version 2's (config/normals_v2.yaml: the same generator, seed and shards).
# Git keeps version 2:
#   mkdir -p results/normals_v2 && git show 174a702:icon/normals/weights/normals.pt \
#     > results/normals_v2/normals.pt
train_normals:
  steps: 600
  batch_size: 8
  crop: 256
  lr: 0.0005
  lr_final: 0.00005
  detail_weight: 2.0
  perturb_prob: 0.75
  fitted_prob: 0.67
  fill_prob: 0.75
  seed: 0
  val_every: 100
  val_samples: 24
  noprior: false      # the image-only pair takes no body: unchanged
  l1_control_steps: 0
  precision: auto
  init_from: results/normals_v2
