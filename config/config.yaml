# Science parameters of the ICON workflow, validated at start-up against
# workflow/schemas/config.schema.yaml (which documents every key and its default).
# Threads, resources and executors belong in a profile (profiles/<name>/config.yaml).

# Folder of inputs, relative to the working directory: one video file, one folder of
# images or one image file per subject.
input_dir: resources/demo/input

frames:
  stride: 1          # keep every stride-th source frame
  fps: null          # or subsample videos to about this rate (frames/s)
  max_frames: 100    # stop after this many kept frames per subject
  max_side: 1024     # downscale frames whose longer side exceeds this (pixels)

segment:
  size: 512          # side of the square RGBA person crop (pixels)
  margin: 0.1        # margin on each side of the bbox, fraction of its longer side
  threshold: 0.5     # threshold on MediaPipe's segmentation probability
  min_area: 0.005    # skip frames whose person mask covers less of the frame

hps:
  params_dir: null     # or a folder of user body parameters ({subject}/{frame}.json)
  video: null          # one shared shape over a subject's frames (null: when > 1 frame)
  iterations: 150      # gradient steps
  silhouette_size: 256 # side of the silhouettes of the mask term (pixels)
  w_keypoints: 1.0     # 2D landmark reprojection
  w_bones: 4.0         # 3D bone directions (MediaPipe world landmarks)
  w_silhouette: 1.0    # body versus person mask
  w_pose_prior: 0.005
  w_shape_prior: 0.01
  w_smooth: 0.1        # temporal smoothness (video)

# Synthetic training/test data (`snakemake synth`); not part of the default target.
synth:
  seed: 0
  shards: {train: 2, val: 1, test-fp: 1, test-nfp: 1}
  subjects_per_shard: 4
  views: 12          # yaw angles per subject
  size: 512          # pixels
  resolution: 256    # ground-truth mesh grid

# Training the implicit function (`snakemake train_implicit`) on synth train/val.
train_implicit:
  steps: 3000
  batch_size: 8192
  lr: 0.001
  seed: 0
  use_body_normal: true
