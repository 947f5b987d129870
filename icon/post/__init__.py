"""Per-frame mesh post-processing: clean, colour, export, look at.

- :mod:`icon.post.clean`: repair, keep the person's piece, fill holes, remesh, smooth;
  watertightness checked (:func:`clean_mesh`; edge counts and connected pieces are
  :mod:`icon.geometry.topology`'s);
- :mod:`icon.post.colour`: vertex colours from the frame (:func:`vertex_colours`);
- :mod:`icon.post.export`: OBJ / PLY / GLB with vertex colours, written atomically;
- :mod:`icon.post.views`: overlay on the frame, turntable (PNGs); contact sheets are
  :mod:`icon.tiles`.

Meshes are numpy arrays: vertices (V, 3) float in the body frame (metres, Z up, facing
-Y), faces (F, 3) int, counter-clockwise = outward.
"""

from icon.post.clean import CleanResult, CleanSettings, clean_mesh
from icon.post.colour import UNSEEN_RULES, diffuse_colours, vertex_colours, visible_vertices
from icon.post.export import GLB_COLOUR_SPACES, write_glb, write_obj, write_ply
from icon.post.views import (
    overlay_image,
    overlay_png,
    turntable_cameras,
    turntable_image,
    turntable_png,
)

__all__ = ["GLB_COLOUR_SPACES", "UNSEEN_RULES", "CleanResult",
           "CleanSettings", "clean_mesh", "diffuse_colours", "overlay_image",
           "overlay_png", "turntable_cameras", "turntable_image", "turntable_png",
           "vertex_colours", "visible_vertices", "write_glb", "write_obj", "write_ply"]
