# An experiment, NOT the packaged checkpoint (it measured worse on the real scan; see
# icon/implicit/weights/README.md, "Trained on the bodies the pipeline fits"): version 5
# fine-tuned with the bodies the pipeline fits as half of its views' bodies:
#   snakemake synth train_implicit --configfile config/config.yaml config/implicit_fitted.yaml
# The data are G version 3's (config/normals_v3.yaml: the same generator, seed and shards,
# and the rule fitted_bodies' fits); the predicted normals come from the packaged G (v3).
synth:
  seed: 0
  shards: {train: 30, val: 2, test-fp: 0, test-nfp: 0}
  subjects_per_shard: 4
  views: 8
  size: 512
  resolution: 256
  cloth: drape
  look: photo
# Half of the views (fitted_fraction) read the body the pipeline fits to that view's
# image (MediaPipe's mask and landmarks, the workflow's hps fit; icon.normals.fitted),
# carried into the view's frame, and the clothed normals G predicts from it; labels stay
# the ground-truth clothed mesh's. Git keeps version 5:
#   git show 5355bce:icon/implicit/weights/implicit.pt > results/implicit_v5.pt
train_implicit:
  steps: 2000
  batch_size: 8192
  lr: 0.0005
  lr_final: 0.00005
  seed: 0
  use_body_normal: true
  silhouette: true
  domain_samples: 4096
  fitted_fraction: 0.5
  init_from: results/implicit_v5.pt
