# Science parameters of the ICON workflow, validated at start-up against
# workflow/schemas/config.schema.yaml (which documents every key and its default).
# Threads, resources and executors belong in a profile (profiles/<name>/config.yaml).

# Folder of inputs, relative to the working directory: one video file, one folder of
# images or one image file per subject.
input_dir: resources/demo/input

# Keep finished stages (results/<subject>/.memo) so that a changed setting reruns only
# the stages it changes; false runs every stage of a job again.
memo: true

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
  iterations: 150      # gradient steps (the last half with the silhouette)
  silhouette_size: 256 # side of the silhouettes of the mask term (pixels)
  w_keypoints: 1.0     # 2D landmark reprojection
  w_bones: 32.0        # 3D bone directions (the 3D landmarks of `lifter`; chosen on val)
  w_silhouette: 1.0    # body versus person mask
  w_pose_prior: 0.005
  w_shape_prior: 0.01
  w_smooth: 0.1        # temporal smoothness (video)
  lifter: null         # 3D landmarks: null (MediaPipe's), packaged (icon/hps/weights: the lifter) or a lifter.pt

# The clothed-normal networks G_front / G_back (stage refine).
normals:
  checkpoint: null     # or a normals.pt from `snakemake train_normals` (null: the packaged one)
  noprior_checkpoint: null  # the image-only pair: the loop targets (refine.loop_normals)

# Normal-guided body refinement (stage refine; icon.refine.loop.RefineSettings).
refine:
  iterations: 20       # loss evaluations (0: no loop, the body stays as fitted; val)
  size: 256            # loop resolution, pixels (a multiple of 32)
  lambda_normal: 6.0   # weight of the front + back normal terms (chosen on val)
  lambda_silhouette: 160.0  # chosen on the val split: icon.bench.refine_tune
  uncovered_weight: 1.0  # weight of mask pixels outside the body (0.5 wins on val only)
  front_weight: 1.0
  back_weight: 1.0
  lr: 0.01             # Adam step size
  repredict_every: 2   # re-predict the clothed normals every k iterations
  patience: 10         # stop after this many iterations without progress (null: never)
  tolerance: 0.001     # relative improvement that counts as progress
  optimize: [shape, global_orient, body_pose, transl]
  snapshot_every: 5    # frames of loop.gif (0: fitted and refined only)
  loop_normals: noprior  # loop targets: noprior (image only; val) or prior (G_f / G_b)
  mirror_normals: true  # average each normal map with the mirrored inputs' (val)

# Implicit reconstruction of the clothed surface (stage reconstruct).
reconstruct:
  checkpoint: null     # or an implicit.pt from `snakemake train_implicit` (null: the packaged one)
  resolution: 256      # final grid cells per axis over the body's cube (a multiple of 8)
  margin_m: 0.15       # how far clothes may reach from the body, metres
  use_body_normal: true
  thin_radius_m: 0.0   # remove thin horizontal plates away from the body (0: off; README)
  thin_body_m: 0.03    # ... only where they are this far outside the body, metres
  depth_carve_m: 0.03  # outside beyond the depth integrated from the normal maps, metres (0: off; README)

# Mesh clean-up (stage clean; icon.post.clean.CleanSettings).
clean:
  repair: true
  keep_largest: true
  min_component_fraction: 0.0
  fill_holes: 100      # close holes with at most this many edges (0: off)
  remesh_edge_m: null  # isotropic remeshing edge length, metres (null: off)
  remesh_iterations: 10
  smooth_iterations: 0
  smoother: taubin     # or laplacian

# Colours of each cleaned mesh (stage colour; icon.stages.colour).
colour:
  texture: false       # also a textured OBJ and GLB (the crop's pixels; ~1.1 s a frame)

# The animatable avatar of each video subject (stage avatar; icon.stages.avatar).
avatar:
  subjects: videos   # or all, none, or a list of subject names
  min_frames: 2
  max_frames: 48     # train on at most this many frames, evenly spaced
  resolution: 160    # marching-cubes grid of the avatar meshes
  influences: 4      # joints per vertex in avatar.glb
  texture_size: 1024 # texels per side of the baked texture (0: vertex colours only)
  motion: {family: dance, keys: 4, frames_per_key: 6, seed: 0}
  train: {}          # overrides of icon.avatar.train.AvatarSettings

# An avatar driven by a filmed motion (rule animate, on demand:
# results/{subject}/animated/{motion}/motion.mp4; icon.stages.animate).
animate:
  fps: null          # null: the motion's own frame rate
  smooth_sigma: 1.0  # temporal smoothing, Gaussian sigma in frames
  resolution: 160    # marching-cubes grid of the video's posed meshes
  influences: 4      # joints per vertex in motion.glb
  size: 256          # video side, pixels

# Synthetic training/test data (`snakemake synth`); not part of the default target.
synth:
  seed: 0
  shards: {train: 2, val: 1, test-fp: 1, test-nfp: 1}
  subjects_per_shard: 4
  views: 12          # yaw angles per subject
  size: 512          # pixels
  resolution: 256    # ground-truth mesh grid
  cloth: drape       # or offset (generator version 1: layers at a fixed offset)
  look: photo        # or plain (one light, Lambert)

# Training the implicit function (`snakemake train_implicit`) on synth train/val.
train_implicit:
  steps: 3000
  batch_size: 8192
  lr: 0.001
  seed: 0
  use_body_normal: true
  silhouette: true     # + the two silhouette channels (false: ICON's 7-d feature alone)
  domain_samples: 4096 # + points per view where reconstruction queries (0: none)

# The paper's comparison table (`snakemake evaluate` -> results/eval/benchmark.md, .csv).
evaluate:
  subjects: 5          # held-out people per test split (test-fp, test-nfp), one view each
  seed: 0
  resolution: 256      # reconstruction grid
  samples: 20000       # surface points per mesh (Chamfer / P2S)
  normal_size: 512     # normal-metric images (4 views)
  rows: null           # all rows (icon.eval.evaluate.ROWS), or a list of row keys

# Training the normal networks (`snakemake train_normals`) on synth train/val.
train_normals:
  steps: 1500
  batch_size: 8
  crop: 256
  lr: 0.001
  detail_weight: 2.0
  perturb_prob: 0.75
  seed: 0
  noprior: true
  l1_control_steps: 0
