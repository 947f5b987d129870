"""Implicit surfaces: fields over 3D space (occupancy, signed distance) and their meshing.

:mod:`icon.implicit.surface` meshes any field's level set coarse-to-fine
(:func:`icon.implicit.surface.extract_surface`), querying the field only near the surface.
"""
