"""Per-frame implicit reconstruction: features -> implicit function -> surface.

The clothed surface is the 0.5 level set of the implicit function evaluated on ICON's
local features of the body and one view's clothed normal maps, localised coarse-to-fine
(:func:`icon.geometry.surface.extract_surface`) over the cube around the body grown by
``margin_m``, and returned in the body frame.

Two facts of the setting bound the field, and are applied before the network's answer:
a point that projects outside the person's mask in the view is outside the person (the
visual hull of one view; the mask is the clothed normal map's foreground), and a point
further than ``margin_m`` from the body is outside (clothes do not reach further):
:func:`in_domain` (training samples this region too). Only the largest connected
piece of the surface is kept. A third bound (``depth_carve_m``; 0 turns it off): a point
far beyond the clothed surfaces that the normal maps integrate to is outside
(:func:`depth_bounds`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch
from scipy import ndimage

from icon.geometry import topology
from icon.geometry.integrate import integrate_normals
from icon.geometry.query import MeshQuery
from icon.geometry.surface import SurfaceResult, extract_surface, thin_parts
from icon.image import bilinear
from icon.implicit.features import BodyFeatures, View
from icon.render.camera import ndc_to_pixel
from icon.render.raycast import RayCaster

#: how far clothes may reach from the body (metres): the extraction box margin
DEFAULT_MARGIN_M = 0.15
#: the thin-plate removal (see the module docstring): half the length of the opening's
#: segment (metres, rounded to grid cells; 0: off), how far outside the body (metres) a
#: point must be to be removed, and the segment's axis (2: the body frame's vertical;
#: None: a ball of that radius)
THIN_RADIUS_M = 0.0
THIN_BODY_M = 0.03
THIN_AXIS: int | None = 2
#: the depth carve (:func:`depth_bounds`): how far (metres) a point may lie in front of
#: the front surface integrated from the front normal map, or behind the back one, before
#: it is outside (0: off; 0.03, the default, chosen on the val split: README, "The depth
#: carve"); the integration's image size divisor; the body prior's weight
#: (:func:`icon.geometry.integrate.integrate_normals`); the body's depth steps (metres)
#: across which the normals are not integrated; and the allowance for loose clothes: the
#: tolerance grows by ``DEPTH_CARVE_REACH_GAIN`` times how far the clothed silhouette
#: reaches beyond the body's within ``DEPTH_CARVE_REACH_RADIUS_M`` of the point's pixel
DEPTH_CARVE_M = 0.03
DEPTH_CARVE_DOWNSAMPLE = 2
DEPTH_CARVE_PRIOR = 1e-2
DEPTH_CARVE_JUMP_M = 0.02
DEPTH_CARVE_REACH_RADIUS_M = 0.15
DEPTH_CARVE_REACH_GAIN = 2.0


def reconstruct(model, body_vertices: np.ndarray, body_faces: np.ndarray, view: View, *,
                resolution: int = 256, margin_m: float = DEFAULT_MARGIN_M,
                use_body_normal: bool = True, batch_size: int = 2**18,
                level: float = 0.5, thin_radius_m: float = THIN_RADIUS_M,
                thin_body_m: float = THIN_BODY_M,
                depth_carve_m: float = DEPTH_CARVE_M) -> SurfaceResult:
    """Mesh the clothed person of one view.

    Args:
        model: an :class:`~icon.implicit.model.ImplicitMLP` (fed the silhouette channels
            too when its ``silhouette`` is true).
        body_vertices: (V, 3) posed body, body frame, metres; body_faces: (F, 3).
        view: camera and clothed normal maps.
        resolution: final grid resolution over the cube (a multiple of 8 times 2^k).
        level: the occupancy at the surface (the paper's 0.5).
        thin_radius_m, thin_body_m: the thin-plate removal (:func:`thin_sheet_filter`
            along the vertical; ``thin_radius_m`` 0, the default, turns it off).
        depth_carve_m: the depth carve's tolerance (:func:`depth_bounds`; 0 turns it
            off).
    """
    features = BodyFeatures(body_vertices, body_faces)
    silhouette = bool(getattr(model, "silhouette", False))
    device = next(model.parameters()).device
    carve = (depth_bounds(view, body_vertices, body_faces, depth_carve_m)
             if depth_carve_m > 0 else None)

    def field(points: np.ndarray) -> np.ndarray:
        # outside the domain (in_domain) the person is absent: the features and the
        # network are evaluated only inside the silhouette, and the network only near
        # the body (about a third of the queries are neither); the closest points decide
        # "near", so the rest of the features are made for the near points only
        out = np.zeros(len(points), dtype=np.float32)
        inside = np.flatnonzero(in_silhouette(points, view))
        if carve is not None and len(inside):
            inside = inside[carve(points[inside])]
        if len(inside):
            pts = points[inside].astype(np.float32)
            cp = features.query.closest(pts, sign=True)
            near = np.flatnonzero(cp.signed_distance < margin_m)
            if len(near):
                f = features.from_closest(pts[near], cp.subset(near), view,
                                          use_body_normal=use_body_normal,
                                          silhouette=silhouette)
                out[inside[near]] = _occupancy(model, f, device)
        return out

    lo, hi = extraction_box(body_vertices, margin_m)
    result = extract_surface(field, lo, hi, resolution=resolution,
                             coarse_resolution=resolution // 8, level=level, inside="above",
                             batch_size=batch_size, fine_dilation=FINE_DILATION,
                             grid_filter=thin_sheet_filter(features.query, thin_radius_m,
                                                           thin_body_m))
    return largest_component(result)


def depth_bounds(view: View, body_vertices: np.ndarray, body_faces: np.ndarray,
                 tolerance_m: float, downsample: int = DEPTH_CARVE_DOWNSAMPLE):
    """The depth carve: a test of whether points lie near or between the clothed surfaces
    that the view's normal maps show.

    The front and back maps are integrated into depth maps
    (:func:`icon.geometry.integrate.integrate_normals`) anchored to the body's own front
    and back depth at the same pixels (prior weight :data:`DEPTH_CARVE_PRIOR`, not
    across the body's depth steps over :data:`DEPTH_CARVE_JUMP_M`), at ``1 / downsample``
    of the image size. Such a surface has the body's offset and the normals' relief, so
    it lies inside loose clothes; the tolerance at a pixel is therefore ``tolerance_m``
    plus :data:`DEPTH_CARVE_REACH_GAIN` times the clothes' reach there: the largest
    image-plane distance from the body's silhouette of any clothed pixel within
    :data:`DEPTH_CARVE_REACH_RADIUS_M` (a skirt reaches far, a suit little). A point
    further than that in front of the front surface or behind the back one is outside.
    Why: the local features cannot see how deep a wide silhouette goes, and the
    implicit function fills plates along the rays there (README, "The depth carve").

    Returns:
        A function of (N, 3) body-frame points -> (N,) bool, False where the point is
        beyond the bounds (True at pixels without an integrated depth).
    """
    camera = view.camera
    size = camera.image_size // downsample
    small = dataclasses.replace(camera, image_size=size)
    body_front, body_back = RayCaster(body_vertices, body_faces,
                                      size=size).render_pair(small)
    mask = view.foreground().reshape(size, downsample, size, downsample).all((1, 3))
    jump = DEPTH_CARVE_JUMP_M * camera.scale if DEPTH_CARVE_JUMP_M > 0 else None
    limits = []
    for normal, body_map in ((view.normal_front, body_front), (view.normal_back, body_back)):
        n = normal.reshape(size, downsample, size, downsample, 3).sum((1, 3))
        n /= np.maximum(np.linalg.norm(n, axis=-1, keepdims=True), 1e-12)
        limits.append(integrate_normals(n, mask, body_map.depth,
                                        prior_weight=DEPTH_CARVE_PRIOR, prior_jump=jump))
    front, back = limits
    pixel_m = 2.0 / size / camera.scale
    reach = ndimage.distance_transform_edt(~body_front.mask) * pixel_m
    reach[~mask] = 0.0
    r = int(round(DEPTH_CARVE_REACH_RADIUS_M / pixel_m))
    yy, xx = np.mgrid[-r:r + 1, -r:r + 1]
    reach = ndimage.maximum_filter(reach, footprint=xx**2 + yy**2 <= r * r)
    tolerance = (tolerance_m + DEPTH_CARVE_REACH_GAIN * reach) * camera.scale

    def may_be_inside(points: np.ndarray) -> np.ndarray:
        ndc = camera.to_ndc(np.asarray(points, np.float64))
        uv = np.clip(np.floor(ndc_to_pixel(ndc[:, :2], size)).astype(int), 0, size - 1)
        rows, cols = uv[:, 1], uv[:, 0]
        z, tol = ndc[:, 2], tolerance[rows, cols]
        # NaN (no integrated depth) compares False: kept
        return ~((z > front[rows, cols] + tol) | (z < back[rows, cols] - tol))

    return may_be_inside


def thin_sheet_filter(body: MeshQuery, radius_m: float = THIN_RADIUS_M,
                      body_m: float = THIN_BODY_M, axis: int | None = THIN_AXIS):
    """A ``grid_filter`` for :func:`~icon.geometry.surface.extract_surface` that makes
    outside the grid points which a binary opening removes and which lie more than
    ``body_m`` metres outside the body ``body`` (signed distance, a
    :class:`~icon.geometry.query.MeshQuery` of the body). The opening's element
    (:func:`~icon.geometry.surface.thin_parts`): a segment along grid ``axis`` reaching
    ``radius_m`` (metres, rounded to whole cells) either side of its centre, or a ball
    of that radius (``axis`` None); ``radius_m`` 0: no filter (None). A removed point's
    value becomes minus its magnitude, so the surface between it and a kept neighbour
    lies where the two values' interpolation crosses zero."""
    if radius_m < 0 or body_m < 0:
        raise ValueError(f"thin_radius_m and thin_body_m must be >= 0, got {radius_m} "
                         f"and {body_m}")
    if radius_m == 0:
        return None

    def apply(u: np.ndarray, lo: np.ndarray, step: np.ndarray) -> np.ndarray:
        radius_cells = int(round(radius_m / float(np.mean(step))))
        idx = np.argwhere(thin_parts(u >= 0, radius_cells, axis))
        if not len(idx):
            return u
        points = (lo + idx * step).astype(np.float32)
        idx = idx[body.closest(points, sign=True).signed_distance > body_m]
        u = u.copy()
        at = tuple(idx.T)
        u[at] = -np.maximum(np.abs(u[at]), THIN_EPS)
        return u

    return apply


#: the least magnitude of a removed grid point's value (normalised units)
THIN_EPS = 1e-3


#: the extraction band's dilation after the first doubling
#: (:func:`icon.geometry.surface.extract_surface`): 0, the surface following finds every
#: piece of the surface that the first doubling sees, and only the largest piece is kept;
#: half the queries of a one-cell band (measured on the frame bench: the same meshes)
FINE_DILATION = 0

#: rows of one network evaluation: blocks whose activations (2^12 x 512 float32, 8 MB) stay
#: in the CPU's caches. 2^14 was about 15% faster than 2^18 on one core; 2^12 is 1.7 times
#: faster than 2^14 on one core (2^10: 2.0) and 1.6 times with two threads on a lightly
#: loaded 2-core machine (the same outputs, bit for bit); on cores shared with many other
#: jobs two threads lose that (their synchronisation waits), which 2^12 keeps small
MLP_ROWS = 2**12


def _occupancy(model, features: np.ndarray, device) -> np.ndarray:
    """(N,) float32 occupancy of (N, D) features, :data:`MLP_ROWS` rows at a time."""
    out = np.empty(len(features), dtype=np.float32)
    with torch.no_grad():
        for i in range(0, len(features), MLP_ROWS):
            block = torch.from_numpy(features[i:i + MLP_ROWS]).to(device)
            out[i:i + MLP_ROWS] = model(block).cpu().numpy()
    return out


def extraction_box(body_vertices: np.ndarray,
                   margin_m: float = DEFAULT_MARGIN_M) -> tuple[np.ndarray, np.ndarray]:
    """(3,), (3,) corners of the cube the surface is extracted in: the body's bounding box
    grown by ``margin_m`` (metres), made a cube about its centre."""
    lo = np.asarray(body_vertices).min(0) - margin_m
    hi = np.asarray(body_vertices).max(0) + margin_m
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2
    return centre - half, centre + half


def in_silhouette(points: np.ndarray, view: View) -> np.ndarray:
    """(N,) bool: (N, 3) body-frame points that project inside the view's silhouette (the
    clothed normal map's foreground)."""
    mask = view.foreground().astype(np.float32)[..., None]
    return bilinear(mask, view.camera.to_pixels(np.asarray(points, np.float64)))[:, 0] > 0.5


def in_domain(points: np.ndarray, view: View, body_distance_m: np.ndarray,
              margin_m: float = DEFAULT_MARGIN_M) -> np.ndarray:
    """(N,) bool: where the field is the network's answer, for (N, 3) body-frame points
    whose signed distances to the body are ``body_distance_m`` (N,) metres: inside the
    view's silhouette (the visual hull of one view) and less than ``margin_m`` from the
    body. Everywhere else the person is absent."""
    return in_silhouette(points, view) & (np.asarray(body_distance_m) < margin_m)


def largest_component(result: SurfaceResult) -> SurfaceResult:
    """The surface's connected piece with the most faces (vertices re-indexed)."""
    vertices, faces = topology.largest_component(result.vertices, result.faces)
    return dataclasses.replace(result, vertices=vertices, faces=faces)
