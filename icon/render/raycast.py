"""Fast non-differentiable rendering by ray casting (open3d's RaycastingScene).

For data synthesis, previews and visibility. Works in the NDC camera frame of
:mod:`icon.render.camera`: orthographic rays through the pixel centres, along -z for the
front view and along +z for the back view (the back map is pixel-aligned with the front;
see the conventions there).

Typical use::

    caster = RayCaster(camera.to_ndc(vertices), faces, size=512)
    front, back = caster.render("front"), caster.render("back")
    rgb = shade(front, albedo_from_vertex_colors(front, faces, colors), light)
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import open3d as o3d

from icon.geometry.check import check_mesh
from icon.geometry.mesh import vertex_normals_np
from icon.render.camera import OrthoCamera, encode_normals, pixel_centers_ndc

#: open3d's id for "no primitive hit"
_MISS = np.uint32(0xFFFFFFFF)
#: rays start this far (NDC) outside the [-1, 1] cube
_RAY_START = 10.0

SIDES = ("front", "back")
#: ray direction along the camera z axis for each side
_DIRECTION = {"front": -1.0, "back": 1.0}


@dataclasses.dataclass
class RenderMaps:
    """What one view of a mesh looks like, per pixel (H = W = size).

    Attributes:
        side: "front" or "back".
        mask: (H, W) bool, a surface was hit.
        depth: (H, W) float32 NDC z of the hit (towards the viewer is +); NaN on background.
        face_id: (H, W) int64 triangle index; -1 on background.
        bary: (H, W, 3) float32 barycentric weights of the triangle's 3 vertices.
        normal: (H, W, 3) float32 unit normal, front camera frame (smooth: barycentric
            interpolation of area-weighted vertex normals); 0 on background.
    """

    side: str
    mask: np.ndarray
    depth: np.ndarray
    face_id: np.ndarray
    bary: np.ndarray
    normal: np.ndarray

    def normal_rgb(self) -> np.ndarray:
        """(H, W, 3) uint8 encoded normal map (see :func:`encode_normals`)."""
        return encode_normals(self.normal, self.mask)


class RayCaster:
    """Ray casting against one triangle mesh; the scene is built once, views are cheap.

    Args:
        vertices: (V, 3) float, in the frame the ``camera`` of :meth:`render` maps from
            (usually the body frame). Without a camera the vertices are taken to be NDC.
        faces: (F, 3) int, counter-clockwise = outward.
        size: image size in pixels (square).
        vertex_normals: (V, 3) optional per-vertex normals in the same frame as the
            vertices (default: area-weighted normals of the mesh).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, size: int = 512,
                 vertex_normals: np.ndarray | None = None):
        v, f = check_mesh(vertices, faces)
        self.vertices = np.ascontiguousarray(v, dtype=np.float32)
        self.faces = np.ascontiguousarray(f)
        self.size = int(size)
        if vertex_normals is None:
            vertex_normals = vertex_normals_np(self.vertices, self.faces)
        self.vertex_normals = np.asarray(vertex_normals, dtype=np.float32)
        self._o3d = o3d
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(self.vertices),
                                 o3d.core.Tensor(self.faces.astype(np.uint32)))
        self._pixel_xy = pixel_centers_ndc(self.size).astype(np.float32)
        self._bbox = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
        lo, hi = self.vertices.min(0), self.vertices.max(0)
        self._corners = lo + self._bbox * (hi - lo)

    def _camera(self, camera: OrthoCamera | None) -> OrthoCamera:
        if camera is None:
            return OrthoCamera(rotation=np.eye(3), scale=1.0, translation=np.zeros(3),
                               image_size=self.size)
        if camera.image_size != self.size:
            raise ValueError(f"camera renders {camera.image_size} px, caster {self.size} px")
        return camera

    def _window(self, camera: OrthoCamera) -> tuple[slice, slice]:
        """Rows and columns of the pixels the mesh's bounding box can cover (+1 px)."""
        uv = camera.to_pixels(self._corners.astype(np.float64))
        lo = np.clip(np.floor(uv.min(0)).astype(int) - 1, 0, self.size)
        hi = np.clip(np.ceil(uv.max(0)).astype(int) + 1, 0, self.size)
        return slice(lo[1], hi[1]), slice(lo[0], hi[0])

    def _rays(self, camera: OrthoCamera, xy: np.ndarray, side: str) -> np.ndarray:
        """(N, 6) float32 rays in the mesh frame through NDC points ``xy`` (N, 2)."""
        if side not in SIDES:
            raise ValueError(f"side must be one of {SIDES}, got {side!r}")
        direction = _DIRECTION[side]
        # from_ndc is affine: p_mesh = R^T (p_ndc - t) / s, so origins = xy @ A + c
        inv = (camera.rotation.T / camera.scale).astype(np.float32)  # (3, 3)
        start = np.array([0.0, 0.0, -direction * _RAY_START])
        rays = np.empty((len(xy), 6), dtype=np.float32)
        rays[:, :3] = xy @ inv[:, :2].T
        rays[:, :3] += camera.from_ndc(start).astype(np.float32)
        # a direction maps without the translation; |d| = 1/scale keeps t in NDC units
        rays[:, 3:] = inv @ np.array([0.0, 0.0, direction], dtype=np.float32)
        return rays

    def cast(self, rays: np.ndarray) -> dict[str, np.ndarray]:
        """Cast arbitrary rays (..., 6) float32 [origin, direction]; open3d's raw answer."""
        out = self.scene.cast_rays(self._o3d.core.Tensor(np.ascontiguousarray(rays)))
        return {k: v.numpy() for k, v in out.items()}

    def _maps(self, camera: OrthoCamera, side: str, pix: np.ndarray) -> RenderMaps:
        """Cast rays through the flat pixel indices ``pix`` and build full-size maps."""
        n = self.size
        hit = self.cast(self._rays(camera, self._pixel_xy.reshape(-1, 2)[pix], side))
        ok = hit["primitive_ids"] != _MISS
        pix, ids = pix[ok], hit["primitive_ids"][ok].astype(np.int64)
        uv = hit["primitive_uvs"][ok]
        # open3d: point = (1 - u - v) * v0 + u * v1 + v * v2
        b = np.empty((len(ids), 3), dtype=np.float32)
        b[:, 1:] = uv
        b[:, 0] = 1.0 - uv[:, 0] - uv[:, 1]
        direction = _DIRECTION[side]
        z = np.float32(-direction * _RAY_START) + np.float32(direction) * hit["t_hit"][ok]
        nrm = np.einsum("nk,nkc->nc", b, self.vertex_normals[self.faces[ids]])
        nrm = nrm @ camera.rotation.T.astype(np.float32)
        nrm /= np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-12)
        mask = np.zeros(n * n, dtype=bool)
        face_id = np.full(n * n, -1, dtype=np.int64)
        depth = np.full(n * n, np.nan, dtype=np.float32)
        bary = np.zeros((n * n, 3), dtype=np.float32)
        normal = np.zeros((n * n, 3), dtype=np.float32)
        mask[pix], face_id[pix], depth[pix], bary[pix], normal[pix] = True, ids, z, b, nrm
        return RenderMaps(side=side, mask=mask.reshape(n, n), depth=depth.reshape(n, n),
                          face_id=face_id.reshape(n, n), bary=bary.reshape(n, n, 3),
                          normal=normal.reshape(n, n, 3))

    def _window_pixels(self, camera: OrthoCamera) -> np.ndarray:
        rows, cols = self._window(camera)
        r, c = np.meshgrid(np.arange(rows.start, rows.stop), np.arange(cols.start, cols.stop),
                           indexing="ij")
        return (r * self.size + c).reshape(-1)

    def render(self, side: str = "front", camera: OrthoCamera | None = None) -> RenderMaps:
        """Render the front or back view (see :class:`RenderMaps`).

        Args:
            side: "front" or "back" (pixel-aligned with the front; see the conventions).
            camera: maps the mesh frame to NDC; None if the vertices already are NDC.
        """
        camera = self._camera(camera)
        return self._maps(camera, side, self._window_pixels(camera))

    def render_pair(self, camera: OrthoCamera | None = None) -> tuple[RenderMaps, RenderMaps]:
        """Front and back maps; back rays are cast only where front rays hit.

        That is exact for any mesh: a back ray runs along the same line as its front ray,
        so it can only hit where the front ray did.
        """
        camera = self._camera(camera)
        front = self._maps(camera, "front", self._window_pixels(camera))
        back = self._maps(camera, "back", np.flatnonzero(front.mask.reshape(-1)))
        return front, back

    def face_visibility(self, maps: RenderMaps | None = None) -> np.ndarray:
        """(F,) bool: the face is seen in at least one pixel of the front view."""
        maps = maps if maps is not None else self.render("front")
        visible = np.zeros(len(self.faces), dtype=bool)
        visible[maps.face_id[maps.mask]] = True
        return visible

    def shadow(self, maps: RenderMaps, light_dir: np.ndarray, camera: OrthoCamera | None = None,
               samples: int = 1, spread: float = 0.0,
               rng: np.random.Generator | None = None) -> np.ndarray:
        """(H, W) float32 fraction of light reaching each hit point (1 = lit).

        Shadow rays leave the hit points towards ``light_dir`` (camera frame, pointing
        TO the light). With ``samples > 1`` the direction is jittered by about ``spread``
        radians, giving soft shadows.
        """
        camera = self._camera(camera)
        light_dir = np.asarray(light_dir, dtype=np.float64)
        light_dir = light_dir / np.linalg.norm(light_dir)
        rng = rng or np.random.default_rng(0)
        pts = np.zeros((int(maps.mask.sum()), 3), dtype=np.float64)
        pts[:, :2] = self._pixel_xy[maps.mask]
        pts[:, 2] = maps.depth[maps.mask]
        pts += 2e-3 * maps.normal[maps.mask]  # leave the surface
        origins = camera.from_ndc(pts).astype(np.float32)
        lit = np.zeros(len(pts), dtype=np.float32)
        for _ in range(samples):
            d = light_dir + (rng.normal(size=3) * spread if samples > 1 else 0.0)
            d_mesh = (camera.rotation.T @ (d / np.linalg.norm(d))).astype(np.float32)
            rays = np.concatenate([origins, np.broadcast_to(d_mesh, origins.shape)], axis=1)
            lit += self.cast(rays)["primitive_ids"] == _MISS
        out = np.ones(maps.mask.shape, dtype=np.float32)
        out[maps.mask] = lit / samples
        return out


def interpolate(maps: RenderMaps, faces: np.ndarray, attribute: np.ndarray) -> np.ndarray:
    """Barycentric interpolation of a per-vertex attribute over the hit pixels.

    Args:
        attribute: (V, C) per-vertex values (colours, UVs, ...).

    Returns:
        (H, W, C) float32; 0 on background.
    """
    attribute = np.asarray(attribute, dtype=np.float32)
    out = np.zeros(maps.mask.shape + attribute.shape[1:], dtype=np.float32)
    tri = np.asarray(faces)[maps.face_id[maps.mask]]
    out[maps.mask] = np.einsum("nk,nkc->nc", maps.bary[maps.mask], attribute[tri])
    return out


def albedo_from_vertex_colors(maps: RenderMaps, faces: np.ndarray, colors: np.ndarray | None,
                              grey=(0.8, 0.8, 0.8)) -> np.ndarray:
    """(H, W, 3) float32 albedo in [0, 1] from (V, 3|4) vertex ``colors`` (uint8, or float
    in [0, 1]; an alpha column is ignored), barycentric over the hit pixels; a uniform
    ``grey`` everywhere when ``colors`` is None."""
    if colors is None:
        return np.broadcast_to(np.asarray(grey, dtype=np.float32), maps.mask.shape + (3,))
    c = np.asarray(colors)
    return interpolate(maps, faces, c[:, :3].astype(np.float32)
                       / (255.0 if c.dtype == np.uint8 else 1.0))


def sample_texture(maps: RenderMaps, face_uvs: np.ndarray, texture: np.ndarray) -> np.ndarray:
    """Albedo from a texture image.

    Args:
        face_uvs: (F, 3, 2) texture coordinates of each triangle corner, (0, 0) = the
            texture's bottom-left (OBJ convention).
        texture: (Ht, Wt, 3) uint8 or float RGB.

    Returns:
        (H, W, 3) float32 albedo in [0, 1]; 0 on background.
    """
    tex = np.asarray(texture, dtype=np.float32)
    if tex.max() > 1.0:
        tex = tex / 255.0
    uv = np.zeros(maps.mask.shape + (2,), dtype=np.float32)
    corner = np.asarray(face_uvs, dtype=np.float32)[maps.face_id[maps.mask]]  # (N, 3, 2)
    uv[maps.mask] = np.einsum("nk,nkc->nc", maps.bary[maps.mask], corner)
    ht, wt = tex.shape[:2]
    map_x = uv[..., 0] * wt - 0.5
    map_y = (1.0 - uv[..., 1]) * ht - 0.5
    out = cv2.remap(tex, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP)
    out[~maps.mask] = 0.0
    return out


def shade(maps: RenderMaps, albedo: np.ndarray, light_dir=(0.3, 0.5, 1.0),
          ambient: float = 0.35, shadow: np.ndarray | None = None,
          background=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Lambertian shading: ``albedo * (ambient + (1 - ambient) * max(0, n . l) * shadow)``.

    Args:
        albedo: (H, W, 3) float in [0, 1] (from :func:`interpolate` or :func:`sample_texture`).
        light_dir: (3,) direction TO the light, camera frame.
        shadow: (H, W) light fraction from :meth:`RayCaster.shadow` (default fully lit).
        background: RGB in [0, 1] for pixels with no surface.

    Returns:
        (H, W, 3) uint8 RGB.
    """
    l = np.asarray(light_dir, dtype=np.float32)
    l = l / np.linalg.norm(l)
    diffuse = np.clip(maps.normal @ l, 0.0, None)
    if shadow is not None:
        diffuse = diffuse * shadow
    rgb = np.asarray(albedo, dtype=np.float32) * (ambient + (1.0 - ambient) * diffuse)[..., None]
    rgb = np.where(maps.mask[..., None], rgb, np.asarray(background, dtype=np.float32))
    return np.clip(np.rint(rgb * 255.0), 0, 255).astype(np.uint8)


def render_normal_maps(vertices: np.ndarray, faces: np.ndarray, camera: OrthoCamera | None = None,
                       size: int = 512) -> tuple[RenderMaps, RenderMaps]:
    """Front and back maps of a mesh (one scene, two casts); see :meth:`RayCaster.render_pair`."""
    size = camera.image_size if camera is not None else size
    return RayCaster(vertices, faces, size=size).render_pair(camera)


def vertex_visibility(vertices: np.ndarray, faces: np.ndarray, camera: OrthoCamera) -> np.ndarray:
    """(V,) bool: the vertex belongs to a triangle seen in the camera's front render
    (:meth:`RayCaster.face_visibility`: hit by a ray through a pixel centre).

    Args:
        vertices: (V, 3) float, body frame, metres.
        faces: (F, 3) int.
        camera: maps the body frame to NDC; its ``image_size`` is the render size.
    """
    faces = np.asarray(faces, dtype=np.int64)
    caster = RayCaster(vertices, faces, size=camera.image_size)
    seen_faces = caster.face_visibility(caster.render("front", camera))
    seen = np.zeros(len(vertices), dtype=bool)
    seen[faces[seen_faces].reshape(-1)] = True
    return seen
