"""Human pose and shape (HPS): the body under the clothes, per frame.

- :mod:`icon.hps.landmarks`: MediaPipe Pose's 33 landmarks (2D in crop pixels, and 3D
  "world" landmarks) of a person crop, and the :class:`~icon.hps.fit.Observation` built
  from them and the person mask.
- :mod:`icon.hps.lifter`: the landmark lifter, a small network trained on the project's
  synthetic people that corrects MediaPipe's 3D landmarks (their depth above all) for the
  fit; :mod:`icon.hps.lifter_train` makes its data and trains it.
- :mod:`icon.hps.fit`: the fitting core, which fits anny's shape, pose and a
  weak-perspective camera to those observations (one shared shape over a video).

The workflow stages that run them per subject are in :mod:`icon.stages.hps`.
"""
