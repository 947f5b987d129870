"""Write meshes with vertex colours as OBJ, PLY and GLB, atomically.

- **OBJ**: ``v x y z r g b`` lines (colours as floats in [0, 1], the extension MeshLab,
  Blender and trimesh read) and 1-based ``f`` lines; body frame as given.
- **PLY**: binary little-endian, float32 ``x y z``, uchar ``red green blue [alpha]``;
  body frame as given.
- **GLB**: binary glTF 2.0 (written by trimesh), colours as the ``COLOR_0`` attribute.
  glTF fixes its axes (+Y up, the asset's front towards +Z), so the body frame (Z up,
  facing -Y) is turned by :data:`~icon.render.camera.GLTF_FROM_BODY` unless
  ``gltf_axes=False``; any glTF viewer then shows the person upright and facing the
  viewer. glTF also fixes the colour space of ``COLOR_0``: linear. Our colours are
  sRGB-encoded (they come from images), so they are converted
  (``colour_space="linear"``, the default; Blender and three.js then show the image's
  colours) and stored as 8-bit normalised values, which costs precision in the darkest
  tones (sRGB levels below ~13 share linear levels 0-1).
  ``colour_space="srgb"`` stores the sRGB values unconverted, bit-exact, as trimesh does
  by itself (viewers show them too light). trimesh's loader returns ``COLOR_0`` as stored,
  without converting back. The vertex and index bufferViews carry their ``target``
  (ARRAY_BUFFER / ELEMENT_ARRAY_BUFFER), which trimesh leaves out; the Khronos
  glTF-Validator then reports no issue at all (``tests/test_glb_check.py``).

Every writer goes through :func:`icon.io.atomic_path`: an interrupted write never leaves
a half-written file under the target name.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from icon.geometry.check import check_mesh
from icon.geometry.texture import uv_to_obj
from icon.image import srgb_to_linear
from icon.io import atomic_path, write_bytes, write_image, write_text
from icon.render.camera import GLTF_FROM_BODY

#: the material name of a textured OBJ
OBJ_MATERIAL = "texture"
#: accepted ``colour_space`` values of :func:`write_glb`
GLB_COLOUR_SPACES = ("linear", "srgb")


def _check(vertices, faces, colours) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    v, f = check_mesh(vertices, faces)
    return v, f, _colours_u8(colours, len(v))


def _colours_u8(colours, n: int) -> np.ndarray | None:
    """(V, 3|4) uint8, or float in [0, 1] (converted), or None."""
    if colours is None:
        return None
    c = np.asarray(colours)
    if c.ndim != 2 or c.shape[0] != n or c.shape[1] not in (3, 4):
        raise ValueError(f"colours must be (V={n}, 3 or 4), got {c.shape}")
    if c.dtype == np.uint8:
        return c
    if np.issubdtype(c.dtype, np.floating):
        if c.size and (c.min() < 0.0 or c.max() > 1.0):
            raise ValueError("float colours must lie in [0, 1]")
        return np.clip(np.rint(c * 255.0), 0, 255).astype(np.uint8)
    raise ValueError(f"colours must be uint8 or float in [0, 1], got {c.dtype}")


def write_obj(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
              colours: np.ndarray | None = None, *, uv: np.ndarray | None = None,
              uv_faces: np.ndarray | None = None, texture: np.ndarray | None = None) -> Path:
    """Wavefront OBJ with optional per-vertex RGB (alpha is dropped: OBJ has none) and an
    optional texture.

    With a texture, ``vt`` lines hold ``uv`` in OBJ's convention (v up; converted from
    glTF's by :func:`icon.geometry.texture.uv_to_obj`), faces read ``f v/vt ...``, and two
    files are written beside ``path``: ``<stem>.mtl`` (one material, ``map_Kd``) and
    ``<stem>.png`` (the texture).

    Args:
        vertices: (V, 3) float, written as given (body frame, metres).
        faces: (F, 3) int, 0-based (written 1-based).
        colours: (V, 3|4) uint8 or float in [0, 1]; None = no colours.
        uv: optional (T, 2) float in [0, 1], glTF convention (v down); uv_faces: (F, 3)
            int into ``uv``, the corners of ``faces`` in order.
        texture: (H, W, 3) uint8 sRGB image, with ``uv``.
    """
    v, f, c = _check(vertices, faces, colours)
    path = Path(path)
    head = "# icon mesh: body frame (Z up, facing -Y), metres\n"
    if (uv is None) != (texture is None) or (uv is None) != (uv_faces is None):
        raise ValueError("uv, uv_faces and texture come together")
    if texture is not None:
        uv = np.asarray(uv, dtype=np.float64)
        uv_faces = np.asarray(uv_faces, dtype=np.int64)
        if uv.ndim != 2 or uv.shape[1] != 2 or uv_faces.shape != f.shape:
            raise ValueError(f"uv must be (T, 2) and uv_faces {f.shape}, got {uv.shape} "
                             f"and {uv_faces.shape}")
        if len(uv_faces) and (uv_faces.min() < 0 or uv_faces.max() >= len(uv)):
            raise ValueError("uv_faces index outside uv")
        head += f"mtllib {path.stem}.mtl\nusemtl {OBJ_MATERIAL}\n"
    if c is None:
        rows, line = v, "v %.6f %.6f %.6f\n"
    else:
        rows = np.concatenate([v, c[:, :3].astype(np.float64) / 255.0], axis=1)
        line = "v %.6f %.6f %.6f %.6f %.6f %.6f\n"
    text = head + (line * len(rows)) % tuple(rows.ravel().tolist())
    if texture is None:
        text += ("f %d %d %d\n" * len(f)) % tuple((f + 1).ravel().tolist())
    else:
        text += ("vt %.6f %.6f\n" * len(uv)) % tuple(uv_to_obj(uv).ravel().tolist())
        corners = np.stack([f + 1, uv_faces + 1], axis=2)  # (F, 3, 2): v/vt
        text += ("f %d/%d %d/%d %d/%d\n" * len(f)) % tuple(corners.ravel().tolist())
        write_image(path.with_suffix(".png"), np.asarray(texture)[..., :3])
        write_text(path.with_suffix(".mtl"),
                   f"# icon texture material\nnewmtl {OBJ_MATERIAL}\nKa 1 1 1\nKd 1 1 1\n"
                   f"Ks 0 0 0\nillum 1\nmap_Kd {path.stem}.png\n")
    write_bytes(path, text.encode("ascii"))
    return path


def write_ply(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
              colours: np.ndarray | None = None) -> Path:
    """Binary little-endian PLY: float32 positions, uchar colours (RGB or RGBA).

    Args: as :func:`write_obj`; an alpha channel is kept.
    """
    v, f, c = _check(vertices, faces, colours)
    fields = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    names = ("red", "green", "blue", "alpha")
    if c is not None:
        fields += [(names[k], "u1") for k in range(c.shape[1])]
    vert = np.empty(len(v), dtype=fields)
    vert["x"], vert["y"], vert["z"] = v[:, 0], v[:, 1], v[:, 2]
    if c is not None:
        for k in range(c.shape[1]):
            vert[names[k]] = c[:, k]
    face = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", (3,))])
    face["n"], face["i"] = 3, f
    ptype = {"<f4": "float", "u1": "uchar"}
    header = ["ply", "format binary_little_endian 1.0",
              "comment icon mesh: body frame (Z up, facing -Y), metres",
              f"element vertex {len(v)}"]
    header += [f"property {ptype[t]} {name}" for name, t in fields]
    header += [f"element face {len(f)}", "property list uchar int vertex_indices",
               "end_header"]
    data = ("\n".join(header) + "\n").encode("ascii") + vert.tobytes() + face.tobytes()
    write_bytes(path, data)
    return Path(path)


#: glTF bufferView targets (glTF 2.0 specification, section 5.11)
_ARRAY_BUFFER, _ELEMENT_ARRAY_BUFFER = 34962, 34963


def _set_view_targets(tree: dict) -> None:
    """Give the bufferViews of the meshes' vertex attributes and indices their ``target``
    (a ``tree_postprocessor`` for trimesh's glTF export, which sets none: the validator's
    BUFFER_VIEW_TARGET_MISSING hint). A view claimed by both kinds (trimesh shares views
    of byte-identical data) is left without one."""
    accessors, views = tree.get("accessors", []), tree.get("bufferViews", [])
    wanted: dict[int, set[int]] = {}
    for mesh in tree.get("meshes", []):
        for prim in mesh.get("primitives", []):
            uses = [(a, _ARRAY_BUFFER) for a in prim.get("attributes", {}).values()]
            if "indices" in prim:
                uses.append((prim["indices"], _ELEMENT_ARRAY_BUFFER))
            for acc, target in uses:
                view = accessors[acc].get("bufferView")
                if view is not None:
                    wanted.setdefault(view, set()).add(target)
    for view, targets in wanted.items():
        if len(targets) == 1:
            views[view]["target"] = targets.pop()


def write_glb(path: str | os.PathLike, vertices: np.ndarray, faces: np.ndarray,
              colours: np.ndarray | None = None, *, gltf_axes: bool = True,
              colour_space: str = "linear", uv: np.ndarray | None = None,
              texture: np.ndarray | None = None) -> Path:
    """Binary glTF (GLB) with vertex colours (``COLOR_0``) or a texture, via trimesh.

    Args: as :func:`write_obj` (colours sRGB-encoded; alpha kept, never converted), plus
        gltf_axes: turn the body frame into glTF's axes
            (:data:`~icon.render.camera.GLTF_FROM_BODY`); False writes the vertices as given.
        colour_space: "linear" (glTF's, converted from sRGB) or "srgb" (unconverted);
            see the module docstring.
        uv: optional (V, 2) float in [0, 1] per vertex, glTF convention (``TEXCOORD_0``;
            a textured mesh has its atlas's vertices, split at seams), with
        texture: (H, W, 3) uint8 sRGB, the material's ``baseColorTexture`` (PNG). glTF
            multiplies it by ``COLOR_0``, so it comes without ``colours``.
    """
    import trimesh  # lazy: trimesh takes 0.6 s to import; OBJ and PLY do without it

    if colour_space not in GLB_COLOUR_SPACES:
        raise ValueError(f"colour_space must be one of {GLB_COLOUR_SPACES}, "
                         f"got {colour_space!r}")
    v, f, c = _check(vertices, faces, colours)
    if (uv is None) != (texture is None):
        raise ValueError("uv and texture come together")
    if texture is not None and c is not None:
        raise ValueError("a textured GLB has no vertex colours (glTF multiplies them)")
    if gltf_axes:
        v = v @ GLTF_FROM_BODY.T
    mesh = trimesh.Trimesh(vertices=v, faces=f, process=False)
    if texture is not None:
        from PIL import Image  # lazy: as trimesh

        uv = np.asarray(uv, dtype=np.float64)
        texture = np.asarray(texture)
        if uv.shape != (len(v), 2):
            raise ValueError(f"uv must be ({len(v)}, 2), got {uv.shape}")
        if texture.ndim != 3 or texture.shape[2] < 3 or texture.dtype != np.uint8:
            raise ValueError(f"texture must be (H, W, 3) uint8, got {texture.shape} "
                             f"{texture.dtype}")
        material = trimesh.visual.material.PBRMaterial(
            baseColorTexture=Image.fromarray(np.ascontiguousarray(texture[..., :3])),
            metallicFactor=0.0, roughnessFactor=1.0)
        # trimesh keeps OBJ's convention (v up) and flips v when it writes glTF
        mesh.visual = trimesh.visual.TextureVisuals(uv=uv_to_obj(uv), material=material)
    if c is not None:
        if colour_space == "linear":
            c = c.copy()
            c[:, :3] = np.rint(srgb_to_linear(c[:, :3] / 255.0) * 255.0).astype(np.uint8)
        rgba = c if c.shape[1] == 4 else np.concatenate(
            [c, np.full((len(c), 1), 255, dtype=np.uint8)], axis=1)
        mesh.visual = trimesh.visual.ColorVisuals(mesh, vertex_colors=rgba)
    with atomic_path(path) as tmp:
        mesh.export(str(tmp), file_type="glb", tree_postprocessor=_set_view_targets)
    return Path(path)
