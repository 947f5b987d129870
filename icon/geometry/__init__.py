"""Geometry on triangle meshes: the input check every mesh-taking function shares
(:mod:`icon.geometry.check`), normals, edges, smoothing (:mod:`icon.geometry.mesh`) and
closest-point / inside queries for many points (:mod:`icon.geometry.query`)."""
