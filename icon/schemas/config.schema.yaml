$schema: "https://json-schema.org/draft/2020-12/schema"
title: ICON workflow configuration
description: >
  Science parameters of the workflow (config/config.yaml). Threads, resources and
  executors do not belong here: they come from the command line or a profile
  (profiles/<name>/config.yaml). Every key has a default; unknown keys are errors.
type: object
additionalProperties: false
properties:
  input_dir:
    description: >
      Folder holding the inputs, relative to the working directory. Each video file
      (.mp4 .mov .avi .mkv .webm .gif) is one subject named after its stem; each
      sub-folder of images is one subject named after the folder; a single image file
      is a one-frame subject.
    type: string
    minLength: 1
    default: resources/demo/input

  memo:
    description: >
      Keep every finished stage of the observe and meshes jobs in results/<subject>/.memo
      (hard links, no copy) and restore it when the job runs again with the same
      settings, inputs and code, so that a changed setting reruns only the stages it
      changes (icon.stages.memo). false: every stage of a job that runs, runs.
    type: boolean
    default: true

  frames:
    description: Frame extraction (stage `frames`).
    type: object
    additionalProperties: false
    default: {}
    properties:
      stride:
        description: Keep every stride-th source frame (ignored for videos when fps is set).
        type: integer
        minimum: 1
        default: 1
      fps:
        description: >
          If set, subsample videos to about this many frames per second (frames/s)
          instead of using stride. Ignored for image folders, which have no timestamps.
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
      max_frames:
        description: Stop after this many kept frames per subject (null = no limit).
        type: [integer, "null"]
        minimum: 1
        default: 100
      max_side:
        description: >
          Downscale (area interpolation) frames whose longer side exceeds this many
          pixels (null = keep the source resolution).
        type: [integer, "null"]
        minimum: 16
        default: 1024

  segment:
    description: Person segmentation and square crops (stage `segment`, MediaPipe Pose).
    type: object
    additionalProperties: false
    default: {}
    properties:
      size:
        description: Side of the square RGBA crop written per kept frame, pixels.
        type: integer
        minimum: 16
        default: 512
      margin:
        description: >
          Margin added on each side of the person's bounding box, as a fraction of its
          longer side (crop side = longer bbox side * (1 + 2 * margin)).
        type: number
        minimum: 0
        default: 0.1
      threshold:
        description: Threshold on MediaPipe's segmentation probability (0..1).
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.5
      min_area:
        description: >
          Skip a frame whose person mask covers less than this fraction of the frame.
        type: number
        minimum: 0
        maximum: 1
        default: 0.005

  hps:
    description: >
      The body under the clothes (stages `landmarks` and `fit_body`): MediaPipe Pose's
      landmarks and the person mask of every kept crop are fitted with the body model's
      shape, pose and a weak-perspective camera.
    type: object
    additionalProperties: false
    default: {}
    properties:
      params_dir:
        description: >
          Optional folder of user-supplied body parameters, relative to the working
          directory: `{params_dir}/{subject}/{frame}.json` (or `.npz`) with the keys of a
          fit output (shape, global_orient, body_pose, transl, camera_rotation,
          camera_scale, camera_translation, image_size) replaces the fit of that frame.
          null = fit every frame.
        type: [string, "null"]
        minLength: 1
        default: null
      video:
        description: >
          Fit a subject's frames as one video (one shared shape, temporal smoothness):
          true, false, or null = true when more than one frame is fitted.
        type: [boolean, "null"]
        default: null
      iterations:
        description: >
          Gradient steps of the fit (the first 20 % on the 3D bones alone, the last half
          with the silhouette).
        type: integer
        minimum: 1
        default: 150
      silhouette_size:
        description: Side of the silhouettes compared in the mask term, pixels.
        type: integer
        minimum: 16
        default: 256
      w_keypoints:
        description: Weight of the robust 2D landmark reprojection term.
        type: number
        minimum: 0
        default: 1.0
      w_bones:
        description: >
          Weight of the 3D bone-direction term (the 3D landmarks of `lifter`); 32 chosen
          on the val split (`python -m icon.bench hps --splits val`).
        type: number
        minimum: 0
        default: 32.0
      w_silhouette:
        description: Weight of the silhouette term (body versus person mask).
        type: number
        minimum: 0
        default: 1.0
      w_pose_prior:
        description: Weight of the pose prior (towards the rest pose).
        type: number
        minimum: 0
        default: 0.005
      w_shape_prior:
        description: Weight of the shape prior (towards the average phenotype).
        type: number
        minimum: 0
        default: 0.01
      w_smooth:
        description: Weight of the temporal smoothness term (video only).
        type: number
        minimum: 0
        default: 0.1
      lifter:
        description: >
          The 3D landmarks the fit uses for depth: null = MediaPipe's world landmarks as
          detected; "packaged" = those corrected by the landmark lifter
          (icon/hps/weights/lifter.pt, icon.hps.lifter, trained on the project's synthetic
          people); or a lifter.pt of `python -m icon.hps.lifter_train train`, relative to the
          working directory. The lifter halves the joint error on poses like its training
          families but does not carry over to unseen poses or to the real scan (see
          icon/hps/weights/README.md), hence off by default. Its file is an input of rule
          fit_body. 3D landmarks that contradict the 2D ones are not used either way.
        type: [string, "null"]
        minLength: 1
        default: null

  normals:
    description: The clothed-normal networks G_front / G_back used by stage `refine`.
    type: object
    additionalProperties: false
    default: {}
    properties:
      checkpoint:
        description: >
          A normal-network checkpoint (normals.pt written by `snakemake train_normals`),
          relative to the working directory; null = the packaged one
          (icon/normals/weights/normals.pt). Its file is an input of rule refine, so new
          weights re-run the refinement.
        type: [string, "null"]
        minLength: 1
        default: null
      noprior_checkpoint:
        description: >
          The image-only normal networks (no body input; normals_noprior.pt of `snakemake
          train_normals` with noprior: true) that give the refinement loop its targets when
          refine.loop_normals is noprior; null = the packaged ones
          (icon/normals/weights/normals_noprior.pt). An input of rule refine then.
        type: [string, "null"]
        minLength: 1
        default: null

  refine:
    description: >
      Normal-guided body refinement (stage `refine`, the paper's Sec. 3.1;
      icon.refine.loop.RefineSettings): the fitted body is moved so that its front and
      back normal maps match predicted clothed normals (loop_normals says which networks)
      and its silhouette the person mask. Afterwards the final clothed normals are
      predicted at the crop's resolution from the refined body.
    type: object
    additionalProperties: false
    default: {}
    properties:
      iterations:
        description: >
          At most this many loss evaluations (the paper: 50; here 20, chosen on the val
          split by the clothed reconstruction's Chamfer distance and the body's error:
          after more iterations the body swells into the clothed silhouette; see
          icon/refine/loop.py RefineSettings). 0 = no loop: the body stays as fitted and
          the final normals are predicted once (the "w/o refinement" variant).
        type: integer
        minimum: 0
        default: 20
      size:
        description: >
          Render resolution of the loop, pixels (the crop, its mask and the body maps are
          resized to it; a multiple of 32, as the normal networks need).
        type: integer
        minimum: 32
        multipleOf: 32
        default: 256
      lambda_normal:
        description: >
          Weight of the normal terms (front + back; the paper 2.0, here 6.0 with the
          image-only targets of loop_normals noprior: chosen on the val split, see
          icon/refine/loop.py RefineSettings).
        type: number
        minimum: 0
        default: 6.0
      lambda_silhouette:
        description: >
          Weight of the silhouette term (body versus person mask; the paper 1.0, here 160:
          chosen on the validation split, see icon/refine/loop.py RefineSettings).
        type: number
        minimum: 0
        default: 160.0
      uncovered_weight:
        description: >
          Inside the silhouette term, the weight of person-mask pixels the body does not
          cover (the clothes and hair can be there), relative to body pixels outside the
          mask (always wrong). 1 is the paper's symmetric |S_body - S_mask|, which swells
          the body into loose clothes. 0.5 is better on the val split but worse on the
          test split and the real scan (see icon/refine/loop.py RefineSettings), so 1.
        type: number
        minimum: 0
        default: 1.0
      front_weight:
        description: Relative weight of the front normal term inside lambda_normal.
        type: number
        minimum: 0
        default: 1.0
      back_weight:
        description: Relative weight of the back normal term inside lambda_normal.
        type: number
        minimum: 0
        default: 1.0
      lr:
        description: Adam step size (see icon/refine/loop.py for the measurements behind 0.01).
        type: number
        exclusiveMinimum: 0
        default: 0.01
      repredict_every:
        description: Re-predict the clothed normals at iteration 0 and every this many iterations.
        type: integer
        minimum: 1
        default: 2
      patience:
        description: >
          Stop early when the loss has not improved by more than `tolerance` for this many
          consecutive iterations (null = never stop early).
        type: [integer, "null"]
        minimum: 1
        default: 10
      tolerance:
        description: Relative improvement of the loss that counts as progress.
        type: number
        minimum: 0
        default: 0.001
      optimize:
        description: Which body parameters move (the others stay as fitted).
        type: array
        items: {type: string, enum: [shape, global_orient, body_pose, transl]}
        uniqueItems: true
        default: [shape, global_orient, body_pose, transl]
      snapshot_every:
        description: >
          Keep the body every this many iterations for loop.gif (0 = only the fitted and
          the refined body).
        type: integer
        minimum: 0
        default: 5
      loop_normals:
        description: >
          Which normal networks give the loop its targets. prior: G_front / G_back (image +
          the body's normals; they lean on the body they are given, so their targets pull
          the body little). noprior: the image-only pair (normals.noprior_checkpoint),
          predicted once; its targets follow the image, not the body. The final normals
          always come from normals.checkpoint. Chosen on the val split with
          `python -m icon.bench refine_tune` (see icon/refine/loop.py RefineSettings).
        type: string
        enum: [prior, noprior]
        default: noprior
      mirror_normals:
        description: >
          Predict every clothed normal map (the loop's targets and the final maps) as the
          average of the networks' answer and their answer for the mirrored image, mask
          and body maps, mirrored back. Smaller errors in every case on the val split
          (see icon/refine/loop.py RefineSettings), for a second pass of the networks.
        type: boolean
        default: true

  reconstruct:
    description: >
      Implicit reconstruction of the clothed surface (stage `reconstruct`): the implicit
      function on ICON's local features of the refined body and the final clothed normal
      maps, localised coarse-to-fine.
    type: object
    additionalProperties: false
    default: {}
    properties:
      checkpoint:
        description: >
          An implicit-function checkpoint (implicit.pt written by `snakemake
          train_implicit`), relative to the working directory; null = the packaged one
          (icon/implicit/weights/implicit.pt). Its file is an input of rule reconstruct.
        type: [string, "null"]
        minLength: 1
        default: null
      resolution:
        description: >
          Final grid cells per axis over the cube around the body (a multiple of 8; the
          coarse level is resolution / 8). 256 is about 8 mm per cell for a standing
          adult.
        type: integer
        minimum: 16
        multipleOf: 8
        default: 256
      margin_m:
        description: How far clothes may reach from the body, metres (the cube's margin).
        type: number
        exclusiveMinimum: 0
        default: 0.15
      use_body_normal:
        description: >
          Feed the body-normal feature F_n^b (false = the paper's "w/o F_n^b" ablation;
          must match how the checkpoint was trained).
        type: boolean
        default: true
      thin_radius_m:
        description: >
          Remove thin horizontal plates away from the body before meshing: the grid
          points that a binary opening with a vertical segment reaching this far (metres)
          either side removes, where they lie more than thin_body_m outside the body
          (icon.implicit.reconstruct.thin_sheet_filter). 0 = off, the default: on the
          synthetic val split it removes the closed hems of skirts as well as the false
          plates real photos get behind the body (README, "Thin plates").
        type: number
        minimum: 0
        default: 0.0
      thin_body_m:
        description: How far outside the body (metres) a thin plate must be to be removed.
        type: number
        minimum: 0
        default: 0.03
      depth_carve_m:
        description: >
          The depth carve: the front and back clothed normal maps are integrated into
          depth maps anchored to the body's own depth (icon.geometry.integrate), and a
          point further than this (metres) in front of the front surface or behind the
          back one, beyond this plus twice how far the clothed silhouette reaches past the
          body's nearby, is outside (icon.implicit.reconstruct.depth_bounds). 0 = off;
          0.03, the default, was chosen on the val split (README, "The depth carve").
        type: number
        minimum: 0
        default: 0.03

  clean:
    description: >
      Clean-up of each raw mesh (stage `clean`; icon.post.clean.CleanSettings), in this
      order: repair, connected pieces, fill holes, remesh, smooth.
    type: object
    additionalProperties: false
    default: {}
    properties:
      repair:
        description: >
          Merge duplicate vertices, drop degenerate and duplicate faces, repair
          non-manifold edges and vertices.
        type: boolean
        default: true
      keep_largest:
        description: Keep only the connected piece with the most faces.
        type: boolean
        default: true
      min_component_fraction:
        description: >
          With keep_largest false, drop the pieces with fewer than this fraction of all
          faces (0 keeps everything).
        type: number
        minimum: 0
        maximum: 1
        default: 0.0
      fill_holes:
        description: Close holes with at most this many boundary edges (0 = off).
        type: integer
        minimum: 0
        default: 100
      remesh_edge_m:
        description: Isotropic remeshing to this edge length, metres (null = off).
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
      remesh_iterations:
        description: Remeshing passes (when remesh_edge_m is set).
        type: integer
        minimum: 1
        default: 10
      smooth_iterations:
        description: Smoothing steps (0 = off).
        type: integer
        minimum: 0
        default: 0
      smoother:
        description: taubin (keeps the volume) or laplacian (cotangent weights; shrinks).
        type: string
        enum: [taubin, laplacian]
        default: taubin

  colour:
    description: >
      Colours of each cleaned mesh from its crop (stage `colour`; icon.stages.colour):
      vertex colours always, and optionally a texture map.
    type: object
    additionalProperties: false
    default: {}
    properties:
      texture:
        description: >
          Also write the mesh with the crop's pixels as a texture (textured.obj / .mtl /
          .png and textured.glb; icon.post.texture): about 1.1 s and 12 MB more a frame.
        type: boolean
        default: false

  avatar:
    description: >
      The animatable avatar of a subject (stage `avatar`; icon.stages.avatar): trained on
      the subject's cleaned, coloured per-frame meshes with visibility-weighted losses,
      coloured from the frames, exported as a rigged GLB and animated to a built-in motion.
    type: object
    additionalProperties: false
    default: {}
    properties:
      subjects:
        description: >
          Which subjects get an avatar in the default target: `videos` (subjects that are
          video files), `all`, `none`, or a list of subject names. An avatar needs several
          poses; one image makes a poor one.
        anyOf:
          - type: string
            enum: [videos, all, none]
          - type: array
            items: {type: string}
        default: videos
      min_frames:
        description: Fewer reconstructed frames than this stops the stage with an error.
        type: integer
        minimum: 1
        default: 2
      max_frames:
        description: Train on at most this many frames, evenly spaced (null = all).
        type: [integer, "null"]
        minimum: 1
        default: 48
      resolution:
        description: Marching-cubes grid of the canonical and posed avatar meshes.
        type: integer
        minimum: 16
        default: 160
      influences:
        description: Joints per vertex in the GLB (a multiple of 4; 4 is what every viewer reads).
        type: integer
        minimum: 4
        multipleOf: 4
        default: 4
      texture_size:
        description: >
          Side in texels of the avatar's texture (a UV atlas of the canonical mesh, xatlas;
          baked from the frames' pixels, each texel from the frames that saw it best), in
          avatar.glb and canonical.obj (+ .mtl, .png). 0 = no texture (vertex colours
          only). Vertex colours stay in canonical.ply and canonical.obj as the fallback.
        type: integer
        minimum: 0
        maximum: 8192
        default: 1024
      motion:
        description: >
          The built-in motion of the animation (icon.avatar.motion.builtin_motion): key
          poses of a pose family, interpolated.
        type: object
        additionalProperties: false
        default: {}
        properties:
          family:
            description: Pose family of the key poses (icon.synth.poses; `dance` is held out of training).
            type: string
            default: dance
          keys: {description: Key poses, type: integer, minimum: 2, default: 4}
          frames_per_key: {description: Frames from one key to the next, type: integer, minimum: 1, default: 6}
          seed: {description: Seed of the key poses, type: integer, minimum: 0, default: 0}
      train:
        description: >
          Training settings (fields of icon.avatar.train.AvatarSettings, which documents
          them; the rest keep that class's defaults). The defaults train in about 5 minutes
          on 2 cores.
        type: object
        additionalProperties: false
        default: {}
        properties:
          seed: {description: Seed of the samples and batches, type: integer, minimum: 0, default: 0}
          device:
            description: Torch device (null = CUDA when present, else the CPU).
            type: [string, "null"]
            default: null
          points_per_frame:
            description: Surface samples drawn from each frame's mesh.
            type: integer
            minimum: 64
            default: 12288
          skin_steps:
            description: Steps of the skinning stage (cycle consistency).
            type: integer
            minimum: 0
            default: 200
          shape_steps:
            description: Steps of the shape stage (IGR).
            type: integer
            minimum: 1
            default: 1000
          pose_dim:
            description: Size of the local pose code of the shape network (0 = no pose conditioning).
            type: integer
            minimum: 0
            default: 32
          unseen_weight:
            description: Loss weight of points the frame's camera did not see (seen points weigh 1).
            type: number
            minimum: 0
            maximum: 1
            default: 0.1
          max_offset_m:
            description: Drop canonical samples farther than this from the canonical body, metres.
            type: number
            exclusiveMinimum: 0
            default: 0.15
          consensus_fraction:
            description: >
              Keep a canonical sample only if at least this fraction of the other frames
              has a sample within consensus_radius_m (0 = off; drops one frame's artefacts).
            type: number
            minimum: 0
            maximum: 1
            default: 0.25
          consensus_radius_m:
            description: Radius of the cross-frame consensus, metres.
            type: number
            exclusiveMinimum: 0
            default: 0.02
          log_every: {description: Log every this many steps, type: integer, minimum: 1, default: 25}
          checkpoint_every:
            description: Checkpoint every this many steps (resumable training).
            type: integer
            minimum: 1
            default: 200

  animate:
    description: >
      An avatar driven by a video subject's filmed motion (rule animate, on demand:
      results/{subject}/animated/{motion}/motion.mp4; icon.stages.animate).
    type: object
    additionalProperties: false
    default: {}
    properties:
      fps:
        description: Frames per second of the video and the animation (null = the motion's own frame rate).
        type: [number, "null"]
        exclusiveMinimum: 0
        default: null
      smooth_sigma:
        description: Temporal smoothing of the motion's rotations and travel, Gaussian sigma in frames (0 = none).
        type: number
        minimum: 0
        default: 1.0
      resolution:
        description: Marching-cubes grid of the video's posed avatar meshes.
        type: integer
        minimum: 16
        default: 160
      influences:
        description: Joints per vertex in motion.glb (a multiple of 4; 4 is what every viewer reads).
        type: integer
        minimum: 4
        multipleOf: 4
        default: 4
      size: {description: Side of the video in pixels, type: integer, minimum: 16, default: 256}

  synth:
    description: >
      Synthetic clothed humans (target `synth`): the project's own training and test data.
      Every shard is an independent job; the same seed gives identical bytes.
    type: object
    additionalProperties: false
    default: {}
    properties:
      seed:
        description: Dataset seed (with the split name and subject index it fixes every sample).
        type: integer
        minimum: 0
        default: 0
      shards:
        description: >
          Number of shards per split. test-nfp draws only from pose families held out of
          the other splits.
        type: object
        additionalProperties: false
        default: {}
        properties:
          train: {type: integer, minimum: 0, default: 2, description: Training shards.}
          val: {type: integer, minimum: 0, default: 1, description: Validation shards.}
          test-fp:
            type: integer
            minimum: 0
            default: 1
            description: Test shards with poses from the training families (as CAPE-FP).
          test-nfp:
            type: integer
            minimum: 0
            default: 1
            description: Test shards with poses from held-out families (as CAPE-NFP).
      subjects_per_shard:
        description: Clothed subjects (meshes) per shard.
        type: integer
        minimum: 1
        default: 4
      views:
        description: Yaw angles rendered per subject (the paper rendered 36).
        type: integer
        minimum: 1
        default: 12
      size:
        description: Image side of every render, pixels.
        type: integer
        minimum: 64
        default: 512
      resolution:
        description: >
          Grid resolution of the ground-truth mesh extraction (isotropic voxels over the
          subject's bounding cube; a multiple of 8 times a power of two, e.g. 128, 256, 384).
        type: integer
        minimum: 64
        default: 256
      cloth:
        description: >
          How garments are made (icon.synth.generate.CLOTH_MODELS): `drape`, cloth that
          bridges the body's concavities, hangs, folds and has structure (collars, open
          fronts and lapels, pockets, belts, cuffs, ties, scarves, hoods; icon.synth.drape);
          or `offset`, layers at a fixed offset over the body (generator version 1, which
          the packaged version-1 checkpoints were trained on).
        type: string
        enum: [drape, offset]
        default: drape
      look:
        description: >
          How views are shaded (icon.synth.generate.LOOKS): `photo`, materials with
          highlights and fabric texture, several coloured lights, a sky/ground ambient,
          ambient occlusion, busy or dark backdrops (icon.synth.look); or `plain`, one
          light and Lambert (generator version 1).
        type: string
        enum: [photo, plain]
        default: photo

  train_implicit:
    description: >
      Training the implicit function (target `train_implicit`) on the synth splits
      train (training) and val (validation).
    type: object
    additionalProperties: false
    default: {}
    properties:
      steps: {type: integer, minimum: 1, default: 3000, description: Optimiser steps.}
      batch_size: {type: integer, minimum: 1, default: 8192, description: Points per step.}
      lr: {type: number, exclusiveMinimum: 0, default: 0.001, description: Initial Adam learning rate.}
      lr_final: {type: number, exclusiveMinimum: 0, default: 0.0001, description: Learning rate at the last step (exponential decay).}
      seed: {type: integer, minimum: 0, default: 0, description: Seed of initialisation and batches.}
      val_every: {type: integer, minimum: 1, default: 250, description: Validate (and checkpoint) every N steps.}
      checkpoint_every: {type: [integer, "null"], minimum: 1, default: null, description: "Also checkpoint every N steps (results/train/implicit_train/checkpoint.pt, the resumable state); null: at the validations only."}
      use_body_normal:
        type: boolean
        default: true
        description: Use the body-normal feature F_n^b (false is the paper's "w/o F_n^b" ablation).
      robust_fraction:
        type: number
        minimum: 0
        maximum: 1
        default: 0.0
        description: >
          Fraction of training views whose features come from a perturbed body and the
          normals the packaged normal networks predict from it (robustness), instead of the
          ground-truth body and normals.
      fitted_fraction:
        type: number
        minimum: 0
        maximum: 1
        default: 0.0
        description: >
          Of the training views not given a perturbed body, the fraction whose features
          come from the body the pipeline fits to the view's image (rule fitted_bodies,
          icon.normals.fitted; carried into the view's frame) and the normals the packaged
          normal networks predict from it; validation likewise. Views whose fit failed
          keep the ground truth.
      view_stride:
        type: integer
        minimum: 1
        default: 1
        description: >
          Use every k-th view of each subject (2 on 8-view shards gives the 4-view shards'
          yaws, cameras and normal maps).
      silhouette:
        type: boolean
        default: true
        description: >
          Add the two silhouette channels to ICON's 7-d feature (signed image distances
          from the point's pixel to the clothed and the body silhouettes' boundaries; see
          icon/implicit/features.py), as the packaged function does; false trains on the
          paper's 7-d feature alone. The reconstruction reads them when the checkpoint
          was trained with them.
      domain_samples:
        type: integer
        minimum: 0
        default: 4096
        description: >
          Extra training points per view, drawn uniformly where reconstruction queries
          the function (inside the view's silhouette, within the default 15 cm margin of
          the body) and labelled by the ground-truth mesh, as the packaged function was
          trained (0: the subjects' own occupancy samples only).
      init_from:
        description: >
          An implicit.pt to start from instead of random weights (fine-tuning on new data,
          e.g. an earlier version's packaged function; its inputs must match `silhouette`).
          null: from scratch.
        type: [string, "null"]
        default: null

  train_normals:
    description: >
      Training the clothed-normal networks G_front / G_back (target `train_normals`) on the
      synth splits train and val; see icon/normals/train.py.
    type: object
    additionalProperties: false
    default: {}
    properties:
      steps: {type: integer, minimum: 1, default: 1500, description: Optimiser steps.}
      batch_size: {type: integer, minimum: 1, default: 8, description: Crops per step.}
      crop: {type: integer, minimum: 32, multipleOf: 32, default: 256, description: Side of the training crops (pixels at the 512^2 image scale).}
      lr: {type: number, exclusiveMinimum: 0, default: 0.001, description: Adam learning rate (constant for 70% of the steps, then cosine decay).}
      lr_final: {type: number, exclusiveMinimum: 0, default: 0.00005, description: Learning rate at the last step.}
      detail_weight: {type: number, minimum: 0, default: 2.0, description: Weight of the multi-scale gradient loss (the perceptual-loss substitute).}
      perturb_prob: {type: number, minimum: 0, maximum: 1, default: 0.75, description: Probability of a perturbed body's normal maps as input.}
      fitted_prob: {type: number, minimum: 0, maximum: 1, default: 0.0, description: "Of the perturbed-body inputs, the share replaced by the body the pipeline fits to the sample (rule fitted_bodies, icon.normals.fitted; validation then uses the fitted bodies)."}
      fill_prob: {type: number, minimum: 0, maximum: 1, default: 0.0, description: "Probability that a perturbed body is also fattened into its clothes by a random fraction of the room there (icon.body.perturb.fill_clothes): the body a silhouette fit gives."}
      reshape_prob: {type: number, minimum: 0, maximum: 1, default: 0.0, description: "Probability that a training sample's perturbed body has another build: gender, muscle and weight redrawn uniformly before the perturbation (icon.normals.data.load_samples), so that the networks take the relief of chest and belly from the image rather than from the body. Validation bodies are not redrawn."}
      pattern_prob: {type: number, minimum: 0, maximum: 1, default: 0.0, description: "Probability of an albedo pattern (stripes, checks, prints, blocks) painted over the person in a training crop, the targets unchanged (icon.normals.data.paint_pattern): so that a print's edges are not read as folds."}
      leak_weight: {type: number, minimum: 0, default: 0.0, description: "Weight of the pattern leak loss: on the crops a pattern was painted over, the masked squared distance between the prediction and the same network's prediction without the pattern (no gradient through it). 0: off; needs pattern_prob > 0."}
      seed: {type: integer, minimum: 0, default: 0, description: Seed of initialisation, perturbations and batches.}
      val_every: {type: integer, minimum: 1, default: 100, description: Validate (and checkpoint) every N steps.}
      checkpoint_every: {type: [integer, "null"], minimum: 1, default: null, description: "Also checkpoint every N steps (results/train/normals_train/checkpoint.pt, the resumable state); null: at the validations only."}
      val_samples: {type: integer, minimum: 1, default: 24, description: Validation images (whole, 512^2).}
      noprior: {type: boolean, default: true, description: Also train the ablation without the body normal input (ICON_N-dagger; the refinement loop's targets with refine.loop_normals noprior).}
      prior: {type: boolean, default: true, description: "Train G_front / G_back (normals.pt); false: the image-only pair alone (noprior must be true), e.g. to fine-tune it."}
      l1_control_steps: {type: integer, minimum: 0, default: 0, description: Also train an L1-only front network for this many steps (the control for the gradient loss).}
      precision: {type: string, enum: [auto, fp32, bf16], default: auto, description: bf16 autocast where the hardware has it (auto), or forced.}
      max_train_samples: {type: [integer, "null"], minimum: 1, default: null, description: Use at most this many training samples.}
      init_from:
        description: >
          A folder with exported networks to start from instead of random weights
          (normals.pt, and normals_noprior.pt when `noprior`; e.g. an earlier version's
          packaged weights, for fine-tuning on new data). null: from scratch.
        type: [string, "null"]
        default: null
      noprior_from_prior:
        type: boolean
        default: false
        description: >
          Start the image-only pair from init_from's pair with the body input (normals.pt)
          instead of normals_noprior.pt: every weight is kept except the stem's on the body
          channels, which are dropped (icon.normals.train.drop_body_input).

  evaluate:
    description: >
      The paper's comparison table (target `evaluate`, icon/eval/evaluate.py, which
      documents the protocol): every row on the same held-out synthetic frames.
    type: object
    additionalProperties: false
    default: {}
    properties:
      subjects: {type: integer, minimum: 1, default: 5, description: Held-out people per test split (test-fp and test-nfp), one 512^2 view each.}
      seed: {type: integer, minimum: 0, default: 0, description: Synth seed of the test people and seed of the body perturbations.}
      resolution: {type: integer, minimum: 64, default: 256, description: Grid of the coarse-to-fine surface extraction (a multiple of 8 times a power of two).}
      samples: {type: integer, minimum: 10000, default: 20000, description: Points sampled on each surface for Chamfer and P2S.}
      normal_size: {type: integer, minimum: 64, default: 512, description: Pixels of the 4 normal-metric views.}
      rows:
        type: [array, "null"]
        items: {type: string, enum: [body_gt, body_perturbed, body_fit, body_gt_icp, ours_gt_body, ours_no_fnb, ours_7d, ours_noprior, ours_perturbed, ours_br, body_fit_br, ours_fit_br, global]}
        default: null
        description: The table rows to produce (null = all, in the table's order).
      implicit: {type: [string, "null"], default: null, description: Implicit-function checkpoint (null = the packaged one).}
      implicit_nobodynormal: {type: [string, "null"], default: null, description: Checkpoint of the "w/o F_n^b" ablation (null = the packaged one).}
      implicit_7d: {type: [string, "null"], default: null, description: Checkpoint of the function on ICON's 7-d feature alone (null = the packaged one).}
      global_model: {type: [string, "null"], default: null, description: Checkpoint of the global-encoder baseline (null = the packaged one).}
