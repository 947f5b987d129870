"""Geometry on triangle meshes: normals, edges, smoothing (:mod:`icon.geometry.mesh`) and
closest-point / inside queries for many points (:mod:`icon.geometry.query`)."""
