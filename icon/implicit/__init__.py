"""Implicit surfaces: fields over 3D space (occupancy, signed distance) and their meshing.

The level sets are meshed coarse-to-fine by :func:`icon.geometry.surface.extract_surface`,
which queries the field only near the surface.
"""
