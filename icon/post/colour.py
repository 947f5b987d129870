"""Vertex colours of a reconstructed mesh from the frame it was reconstructed from.

Seen vertices
-------------
A vertex is **seen** when nothing of the mesh lies in front of it along its viewing ray
(one orthographic ray per vertex, cast with :class:`~icon.render.raycast.RayCaster`; the
first hit may be at most ``depth_tolerance`` NDC in front of the vertex) and, if a person
mask is given, it projects onto the person. Testing each vertex on its own ray, rather
than through the faces a rendered image shows (:meth:`RayCaster.face_visibility`), keeps
the test exact for meshes whose faces are smaller than a pixel. A seen vertex takes the
image colour at its projection, bilinearly interpolated over the mask's pixels only, so a
vertex on the silhouette does not pick up the background.

The other vertices (rule)
-------------------------
``unseen="ray"`` (default; what the paper's pixel-aligned texture does): a hidden vertex
that projects onto the person takes the colour of the front pixel on its viewing ray, so
the back of the person repeats the front's colours (right for most clothes, whose backs
are cut from the same cloth). ``unseen="diffuse"``: every hidden vertex takes the
colours of the seen ones diffused over the mesh graph instead (on a real robe this
smears the sides' shading and a hand's colour over the back). ``diffuse_where`` picks
the diffused colours for some hidden vertices whatever the rule: the colour stage passes
the head's (:func:`head_vertices`), whose back would otherwise wear the face; it gets
the colours of the hair and skin seen around it.

Either way, the vertices that are left without a colour (the ones that project off the
person or off the image, e.g. the far side of an arm seen edge-on) are filled by
diffusion over the mesh graph: in waves, each uncoloured vertex next to coloured ones
takes the mean of its coloured neighbours, until all are coloured; then the filled
values are smoothed a little (:func:`~icon.geometry.mesh.smooth_vertex_values`, filled
vertices only) so that the waves leave no streaks. A piece of the mesh with no coloured
vertex at all gets :data:`FALLBACK_COLOUR`.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from icon.geometry.check import check_mesh
from icon.geometry.mesh import smooth_vertex_values, vertex_adjacency
from icon.image import masked_bilinear
from icon.render.camera import OrthoCamera
from icon.render.raycast import RayCaster

#: rules for vertices the camera does not see
UNSEEN_RULES = ("ray", "diffuse")
#: default depth tolerance of the visibility test (NDC; about 2 mm for a person framed
#: as the segment stage frames one, ~1 NDC unit per metre)
DEPTH_TOLERANCE_NDC = 2e-3
#: smoothing steps applied to diffused colours
FILL_SMOOTH_ITERATIONS = 4
#: colour of mesh pieces that no coloured vertex reaches (mid grey)
FALLBACK_COLOUR = (128, 128, 128)
#: NDC distance the visibility rays start in front of the mesh's nearest point
_RAY_MARGIN = 1.0
#: a bilinear sample needs at least this much mask weight to count as on the person
_MIN_MASK_WEIGHT = 0.5


@dataclasses.dataclass(frozen=True)
class _Projection:
    ndc: np.ndarray  # (V, 3) float64
    uv: np.ndarray  # (V, 2) float64 continuous pixels of the image


def _check_inputs(vertices, faces, image_rgb, camera, mask):
    v, f = check_mesh(vertices, faces)
    img = np.asarray(image_rgb)
    if img.ndim != 3 or img.shape[2] < 3 or img.dtype != np.uint8:
        raise ValueError(f"image_rgb must be (H, W, 3) uint8, got {img.shape} {img.dtype}")
    if img.shape[0] != img.shape[1]:
        raise ValueError(f"the camera renders square images; got {img.shape[:2]}")
    if not isinstance(camera, OrthoCamera):
        raise TypeError(f"camera must be an OrthoCamera, got {type(camera).__name__}")
    if mask is not None:
        mask = np.asarray(mask)
        if mask.shape != img.shape[:2]:
            raise ValueError(f"mask must be {img.shape[:2]}, got {mask.shape}")
        if mask.dtype != bool:
            mask = mask > (127 if mask.dtype == np.uint8 else 0.5)
    return v, f, img[..., :3], mask


def visible_vertices(vertices: np.ndarray, faces: np.ndarray, camera: OrthoCamera, *,
                     depth_tolerance: float = DEPTH_TOLERANCE_NDC) -> np.ndarray:
    """(V,) bool: no part of the mesh is in front of the vertex, seen from ``camera``.

    One ray per vertex, along the camera's viewing direction through the vertex; the
    vertex is visible if the first hit is at most ``depth_tolerance`` (NDC) in front of
    it. Vertices used by no face are not visible.

    Args:
        vertices: (V, 3) float, body frame, metres; faces: (F, 3) int.
        camera: body frame -> NDC (its image size does not matter here).
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) == 0:
        return np.zeros(len(v), dtype=bool)
    ndc = camera.to_ndc(v)
    start_z = ndc[:, 2].max() + _RAY_MARGIN
    origin = ndc.copy()
    origin[:, 2] = start_z
    rays = np.empty((len(v), 6), dtype=np.float32)
    rays[:, :3] = camera.from_ndc(origin)
    # direction -z in NDC, length 1/scale in the body frame, so t_hit is in NDC units
    rays[:, 3:] = camera.rotation.T @ np.array([0.0, 0.0, -1.0]) / camera.scale
    hit = RayCaster(v, f, size=camera.image_size).cast(rays)
    t = hit["t_hit"].astype(np.float64)  # inf on a miss (cannot happen for a used vertex)
    used = np.zeros(len(v), dtype=bool)
    used[f.reshape(-1)] = True
    return used & (t >= (start_z - ndc[:, 2]) - depth_tolerance)


def diffuse_colours(colours: np.ndarray, known: np.ndarray, faces: np.ndarray, *,
                    smooth_iterations: int = FILL_SMOOTH_ITERATIONS,
                    adjacency=None) -> np.ndarray:
    """Fill the unknown vertices' colours from the known ones over the mesh graph.

    In waves: every unknown vertex with known neighbours takes their mean and becomes
    known; repeated until no unknown vertex touches a known one. The filled vertices are
    then smoothed ``smooth_iterations`` times (the known ones keep their colours).
    Vertices no known vertex reaches get :data:`FALLBACK_COLOUR`.

    Args:
        colours: (V, C) float; values at unknown vertices are ignored.
        known: (V,) bool.
        faces: (F, 3) int.
        adjacency: optional precomputed :func:`~icon.geometry.mesh.vertex_adjacency`.

    Returns:
        (V, C) float64.
    """
    x = np.array(colours, dtype=np.float64).reshape(len(known), -1)
    known = np.asarray(known, dtype=bool).copy()
    fixed = known.copy()
    adjacency = adjacency if adjacency is not None else vertex_adjacency(faces, len(known))
    x[~known] = 0.0
    while not known.all():
        k = known.astype(np.float64)
        count = adjacency @ k
        front = ~known & (count > 0)
        if not front.any():
            break
        total = adjacency @ (x * k[:, None])
        x[front] = total[front] / count[front, None]
        known |= front
    fallback = np.resize(np.asarray(FALLBACK_COLOUR, dtype=np.float64), x.shape[1])
    x[~known] = fallback
    for _ in range(smooth_iterations):
        smoothed = smooth_vertex_values(x, faces, 1, adjacency=adjacency)
        x = np.where(fixed[:, None], x, smoothed)
    return x.reshape(np.shape(colours))


def vertex_colours(vertices: np.ndarray, faces: np.ndarray, image_rgb: np.ndarray,
                   camera: OrthoCamera, mask: np.ndarray | None = None, *,
                   unseen: str = "ray", diffuse_where: np.ndarray | None = None,
                   depth_tolerance: float = DEPTH_TOLERANCE_NDC
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Per-vertex colours from one image (see the module docstring for the rule).

    Args:
        vertices: (V, 3) float, body frame, metres; faces: (F, 3) int.
        image_rgb: (S, S, 3) uint8 RGB, the view ``camera`` renders (any S: NDC does not
            depend on the image size).
        camera: body frame -> NDC of the image.
        mask: (S, S) bool (or uint8 > 127 / float > 0.5) person mask; None = every pixel.
        unseen: "ray" or "diffuse", the rule for hidden vertices.
        diffuse_where: optional (V,) bool: hidden vertices there take diffused colours
            whatever ``unseen`` says (e.g. :func:`head_vertices`).
        depth_tolerance: NDC; see :func:`visible_vertices`.

    Returns:
        colours: (V, 3) uint8 RGB.
        seen: (V,) bool, the vertices that took their colour from their own pixel.
    """
    if unseen not in UNSEEN_RULES:
        raise ValueError(f"unseen must be one of {UNSEEN_RULES}, got {unseen!r}")
    v, f, img, mask = _check_inputs(vertices, faces, image_rgb, camera, mask)
    size = img.shape[0]
    cam = dataclasses.replace(camera, image_size=size)
    weight = np.ones(img.shape[:2], dtype=np.float32) if mask is None else mask
    sampled, on_person = masked_bilinear(img, weight, cam.to_pixels(v))
    on_person = on_person >= _MIN_MASK_WEIGHT
    seen = visible_vertices(v, f, cam, depth_tolerance=depth_tolerance) & on_person
    known = on_person if unseen == "ray" else seen
    if diffuse_where is not None:
        diffuse_where = np.asarray(diffuse_where, dtype=bool)
        if diffuse_where.shape != (len(v),):
            raise ValueError(f"diffuse_where must be ({len(v)},) bool, got shape "
                             f"{diffuse_where.shape}")
        known = known & (seen | ~diffuse_where)
    colours = diffuse_colours(sampled, known, f)
    return np.clip(np.rint(colours), 0, 255).astype(np.uint8), seen


def head_vertices(vertices: np.ndarray, body_vertices: np.ndarray,
                  body_parts: np.ndarray, head_part: int) -> np.ndarray:
    """(V,) bool: the mesh vertices whose nearest vertex of the posed body (B, 3) (same
    frame, metres) has the part label ``head_part`` (``body_parts``: (B,) int, e.g.
    :attr:`~icon.body.model.BodyModel.part_labels`)."""
    from scipy.spatial import cKDTree  # lazy: only the colour stage needs it

    body_vertices = np.asarray(body_vertices, dtype=np.float64)
    body_parts = np.asarray(body_parts)
    if body_parts.shape != (len(body_vertices),):
        raise ValueError(f"body_parts must be ({len(body_vertices)},), got {body_parts.shape}")
    _, nearest = cKDTree(body_vertices).query(np.asarray(vertices, dtype=np.float64))
    return body_parts[nearest] == head_part
