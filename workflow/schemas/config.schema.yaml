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
        description: Gradient steps of the fit.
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
        description: Weight of the 3D bone-direction term (MediaPipe's world landmarks).
        type: number
        minimum: 0
        default: 4.0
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
      seed: {type: integer, minimum: 0, default: 0, description: Seed of initialisation and batches.}
      use_body_normal:
        type: boolean
        default: true
        description: Use the body-normal feature F_n^b (false is the paper's "w/o F_n^b" ablation).
