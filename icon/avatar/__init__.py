"""Animatable avatars from per-frame clothed meshes (SCANimate-style, visibility-aware).

- :mod:`icon.avatar.canonical`: linear blend skinning canonical <-> posed, the body's
  closest-point weights, the learned forward / inverse skinning fields and their cycle loss.
- :mod:`icon.avatar.shape`: the pose-conditioned canonical SDF and its IGR losses.
- :mod:`icon.avatar.train`: :func:`~icon.avatar.train.train_avatar`.
- :mod:`icon.avatar.animate`: posing a trained avatar, sequences and turntables.
- :mod:`icon.avatar.export`: rigged glTF export.
"""
