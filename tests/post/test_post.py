"""Mesh post-processing (icon.post): cleaning, colours, exports, pictures."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from mesh_helpers import join, sphere, trimesh_watertight

from icon.geometry.topology import keep_faces, mesh_topology
from icon.io import read_image
from icon.post import (
    CleanSettings,
    clean_mesh,
    diffuse_colours,
    overlay_image,
    overlay_png,
    turntable_cameras,
    turntable_png,
    vertex_colours,
    visible_vertices,
    write_glb,
    write_obj,
    write_ply,
)
from icon.post.colour import FALLBACK_COLOUR, head_vertices
from icon.post.views import TURNTABLE_BACKGROUND
from icon.render.camera import GLTF_FROM_BODY, OrthoCamera

RED, BLUE = (220, 30, 30), (30, 40, 210)





# ---------------------------------------------------------------- clean_mesh


def test_floater_is_removed_and_the_person_is_watertight(posed_body) -> None:
    v, f = posed_body
    floater = sphere(2, 0.05, v.max(0) + 0.3)  # a blob beside the head
    dv, df = join((v, f), floater)
    res = clean_mesh(dv, df)
    # anny's body plus its 3 small parts (eyes etc.), and the floater: only the body stays
    parts = trimesh.Trimesh(v, f, process=False).split(only_watertight=False)
    person = max(parts, key=lambda p: len(p.faces))
    assert res.watertight and trimesh_watertight(res.vertices, res.faces)
    assert res.components_removed == (len(parts) - 1) + 1  # the small parts and the floater
    assert len(res.faces) == len(person.faces) and len(res.vertices) == len(person.vertices)
    assert np.all(res.vertices.max(0) <= v.max(0) + 1e-9)  # nothing of the floater
    np.testing.assert_allclose(np.sort(res.vertices, axis=0), np.sort(person.vertices, axis=0))
    assert res.report["input"]["faces"] == len(df)
    assert res.report["output"]["watertight"] is True
    json.dumps(res.report)  # the report is JSON-ready
    assert [s["step"] for s in res.report["steps"]] == ["repair", "components"]


def test_min_component_fraction_keeps_big_pieces() -> None:
    big, mid, small = sphere(3, 0.5), sphere(3, 0.2, (2, 0, 0)), sphere(1, 0.05, (-2, 0, 0))
    v, f = join(big, mid, small)
    frac = 0.05  # small has 80 of 2640 faces (3%), mid 1280 (48%)
    res = clean_mesh(v, f, CleanSettings(keep_largest=False, min_component_fraction=frac))
    assert res.components_removed == 1 and len(res.faces) == len(big[1]) + len(mid[1])
    assert res.watertight
    keep_all = clean_mesh(v, f, CleanSettings(keep_largest=False))
    assert keep_all.components_removed == 0 and len(keep_all.faces) == len(f)


def test_fill_holes_closes_a_small_hole_only() -> None:
    v, f = sphere(3)
    fan = np.any(f == 7, axis=1)
    hv, hf, _ = keep_faces(v, f, ~fan)
    assert not clean_mesh(hv, hf).watertight  # no filling by default
    res = clean_mesh(hv, hf, CleanSettings(fill_holes=30))
    assert res.watertight and trimesh_watertight(res.vertices, res.faces)
    assert res.report["steps"][-1]["holes"] == [1, 0]
    # a cap of ~50 boundary edges stays open when only holes up to 10 edges are filled
    cap = np.all(v[f][:, :, 2] > 0.35, axis=1)
    cv, cf, _ = keep_faces(v, f, ~cap)
    assert mesh_topology(cf).boundary_edges > 10
    assert not clean_mesh(cv, cf, CleanSettings(fill_holes=10)).watertight
    assert clean_mesh(cv, cf, CleanSettings(fill_holes=1000)).watertight


def test_repair_merges_duplicated_vertices() -> None:
    v, f = sphere(2)
    # a "triangle soup": every face with its own three vertices
    soup_v, soup_f = v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3)
    assert not mesh_topology(soup_f).watertight
    res = clean_mesh(soup_v, soup_f)
    assert res.watertight and len(res.vertices) == len(v) and res.components_removed == 0


def test_taubin_smoothing_denoises_without_shrinking() -> None:
    v, f = sphere(4, 0.5)
    rng = np.random.default_rng(0)
    noisy = v + rng.normal(scale=0.005, size=v.shape)
    res = clean_mesh(noisy, f, CleanSettings(smooth_iterations=10, smoother="taubin"))
    r_before = np.linalg.norm(noisy, axis=1)
    r_after = np.linalg.norm(res.vertices, axis=1)
    assert res.watertight
    assert r_after.std() < 0.5 * r_before.std()
    assert abs(r_after.mean() - 0.5) < 0.005
    lap = clean_mesh(noisy, f, CleanSettings(smooth_iterations=10, smoother="laplacian"))
    assert np.linalg.norm(lap.vertices, axis=1).mean() < r_after.mean()  # Laplacian shrinks


def test_remesh_reaches_the_target_edge_length() -> None:
    v, f = sphere(3, 0.5)
    target = 0.05
    res = clean_mesh(v, f, CleanSettings(remesh_edge_m=target, remesh_iterations=5))
    edges = trimesh.Trimesh(res.vertices, res.faces, process=False).edges_unique_length
    assert res.watertight
    assert 0.7 * target < np.median(edges) < 1.3 * target


def test_bad_settings_and_inputs_are_rejected() -> None:
    with pytest.raises(ValueError, match="smoother"):
        CleanSettings(smoother="bilateral")
    with pytest.raises(ValueError, match="fill_holes"):
        CleanSettings(fill_holes=-1)
    with pytest.raises(ValueError, match="min_component_fraction"):
        CleanSettings(min_component_fraction=1.5)
    v, f = sphere(1)
    with pytest.raises(ValueError, match="do not exist"):
        clean_mesh(v, f + len(v))
    with pytest.raises(ValueError, match=r"\(V, 3\)"):
        clean_mesh(v[:, :2], f)


# ---------------------------------------------------------------- colours


def _two_colour_image(size: int = 256) -> np.ndarray:
    """Left half RED, right half BLUE."""
    img = np.empty((size, size, 3), dtype=np.uint8)
    img[:, : size // 2] = RED
    img[:, size // 2:] = BLUE
    return img


def _front_camera(v, size: int = 256) -> OrthoCamera:
    return OrthoCamera.fit(v, image_size=size, center=np.zeros(3), extent=1.5)


def test_visibility_matches_the_analytic_answer_and_occlusion() -> None:
    v, f = sphere(4, 0.5)
    cam = _front_camera(v)
    seen = visible_vertices(v, f, cam)
    toward = cam.rotate_normals(v / 0.5)[:, 2]  # camera-frame normal z of the sphere
    assert seen[toward > 0.05].all() and not seen[toward < -0.05].any()
    # a small sphere hidden right behind the big one (the body faces -Y: behind is +Y)
    hidden = sphere(2, 0.1, (0.0, 0.8, 0.0))
    jv, jf = join((v, f), hidden)
    seen2 = visible_vertices(jv, jf, cam)
    assert not seen2[len(v):].any()
    clear = np.abs(toward) > 0.05  # away from the silhouette, where grazing rays decide
    np.testing.assert_array_equal(seen2[: len(v)][clear], seen[clear])


def test_two_colour_image_lands_on_the_right_vertices() -> None:
    v, f = sphere(4, 0.5)
    cam = _front_camera(v)
    colours, seen = vertex_colours(v, f, _two_colour_image(), cam)
    u = cam.to_pixels(v)[:, 0]
    left, right = seen & (u < 126), seen & (u > 130)
    assert left.sum() > 500 and right.sum() > 500
    np.testing.assert_array_equal(colours[left], np.broadcast_to(RED, (left.sum(), 3)))
    np.testing.assert_array_equal(colours[right], np.broadcast_to(BLUE, (right.sum(), 3)))
    # the subject's left (+X) is on the image's right
    assert np.all(v[right, 0] > 0) and np.all(v[left, 0] < 0)


def test_unseen_vertices_take_the_front_pixel_on_their_ray() -> None:
    v, f = sphere(4, 0.5)
    cam = _front_camera(v)
    colours, seen = vertex_colours(v, f, _two_colour_image(), cam, unseen="ray")
    u = cam.to_pixels(v)[:, 0]
    back = ~seen
    assert back.sum() > 1000
    assert (back & (u < 126)).sum() > 300 and (back & (u > 130)).sum() > 300
    assert np.all(colours[back & (u < 126)] == RED)
    assert np.all(colours[back & (u > 130)] == BLUE)


def test_unseen_vertices_diffuse_from_the_seen_ones() -> None:
    v, f = sphere(4, 0.5)
    cam = _front_camera(v)
    colours, seen = vertex_colours(v, f, _two_colour_image(), cam, unseen="diffuse")
    back = ~seen
    c = colours[back].astype(float)
    # every back colour is a blend of the two: no green beyond the two colours' own, and
    # the far left of the back is red-dominated, the far right blue-dominated
    assert np.all(c[:, 1] <= max(RED[1], BLUE[1]) + 1)
    far_left, far_right = back & (v[:, 0] < -0.4), back & (v[:, 0] > 0.4)
    assert np.all(colours[far_left, 0] > colours[far_left, 2])
    assert np.all(colours[far_right, 2] > colours[far_right, 0])


def test_diffuse_where_overrides_the_ray_rule_for_its_hidden_vertices() -> None:
    """The colour stage's head rule: hidden vertices in ``diffuse_where`` take the
    diffused colours (all of them: the "diffuse" rule's), the others keep their ray's."""
    v, f = sphere(4, 0.5)
    cam = _front_camera(v)
    img = _two_colour_image()
    ray, seen = vertex_colours(v, f, img, cam, unseen="ray")
    diffused, _ = vertex_colours(v, f, img, cam, unseen="diffuse")
    none, _ = vertex_colours(v, f, img, cam, diffuse_where=np.zeros(len(v), bool))
    np.testing.assert_array_equal(none, ray)
    every, _ = vertex_colours(v, f, img, cam, diffuse_where=np.ones(len(v), bool))
    np.testing.assert_array_equal(every, diffused)
    # a green "face" in the middle of a red cap, as a face is within hair: the ray rule
    # puts it on the cap's back too
    top = v[:, 2] > 0.2  # a cap of the sphere, as the head is of a person
    uv = cam.to_pixels(v)
    centre = uv[seen & top].mean(0)
    rows, cols = np.mgrid[:256, :256]
    face = np.full_like(img, RED)
    face[(cols + 0.5 - centre[0]) ** 2 + (rows + 0.5 - centre[1]) ** 2 < 10 ** 2] = (40, 200, 40)
    ray, seen = vertex_colours(v, f, face, cam, unseen="ray")
    part, part_seen = vertex_colours(v, f, face, cam, diffuse_where=top)
    np.testing.assert_array_equal(part_seen, seen)
    np.testing.assert_array_equal(part[seen], ray[seen])
    np.testing.assert_array_equal(part[~seen & ~top], ray[~seen & ~top])
    behind_face = ~seen & top & (np.linalg.norm(uv - centre, axis=1) < 8)
    assert behind_face.sum() >= 8
    assert np.all(ray[behind_face] == (40, 200, 40))
    # diffused from the cap's seen rim, which is red at its sides: not the face's green
    assert (part[behind_face, 0] > part[behind_face, 1]).mean() > 0.5
    with pytest.raises(ValueError, match="diffuse_where"):
        vertex_colours(v, f, img, cam, diffuse_where=top[:-1])


def test_head_vertices_follow_the_nearest_body_vertex() -> None:
    body = np.array([[0.0, 0.0, 1.6], [0.0, 0.0, 1.0], [0.0, 0.0, 0.3]])
    parts = np.array([1, 0, 9])
    mesh = np.array([[0.05, 0.0, 1.55], [0.1, 0.0, 1.25], [0.0, 0.1, 1.35], [0.0, 0.0, 0.0]])
    np.testing.assert_array_equal(head_vertices(mesh, body, parts, head_part=1),
                                  [True, False, True, False])
    with pytest.raises(ValueError, match="body_parts"):
        head_vertices(mesh, body, parts[:2], head_part=1)


def test_mask_limits_the_seen_vertices_and_a_lost_piece_gets_the_fallback() -> None:
    v, f = sphere(4, 0.5)
    far = sphere(1, 0.1, (5.0, 0.0, 0.0))  # off the image
    jv, jf = join((v, f), far)
    cam = _front_camera(v)
    mask = np.zeros((256, 256), dtype=bool)
    mask[:, :128] = True  # only the left half is the person
    colours, seen = vertex_colours(jv, jf, _two_colour_image(), cam, mask=mask)
    u = cam.to_pixels(jv)[:, 0]
    assert not seen[u > 129].any() and seen[: len(v)][u[: len(v)] < 120].any()
    # the right half of the sphere, off the mask, is filled from the red left half
    right = (np.arange(len(jv)) < len(v)) & (u > 140)
    assert np.all(colours[right, 0] > colours[right, 2])
    np.testing.assert_array_equal(colours[len(v):], np.broadcast_to(FALLBACK_COLOUR,
                                                                    (len(far[0]), 3)))


def test_diffuse_colours_keeps_known_values() -> None:
    v, f = sphere(2)
    known = v[:, 0] < 0
    values = np.where(known[:, None], 100.0, -1.0) * np.ones((len(v), 3))
    out = diffuse_colours(values, known, f)
    np.testing.assert_array_equal(out[known], 100.0)
    np.testing.assert_allclose(out[~known], 100.0)


def test_colour_inputs_are_checked() -> None:
    v, f = sphere(1)
    cam = _front_camera(v)
    with pytest.raises(ValueError, match="uint8"):
        vertex_colours(v, f, np.zeros((256, 256, 3)), cam)
    with pytest.raises(ValueError, match="square"):
        vertex_colours(v, f, np.zeros((256, 200, 3), np.uint8), cam)
    with pytest.raises(ValueError, match="unseen"):
        vertex_colours(v, f, _two_colour_image(), cam, unseen="mirror")


# ---------------------------------------------------------------- exports


def _srgb_to_linear_u8(c: np.ndarray) -> np.ndarray:
    """Reference: the IEC 61966-2-1 decoding, written out per value."""
    out = []
    for s in (c.reshape(-1) / 255.0).tolist():
        lin = s / 12.92 if s <= 0.04045 else ((s + 0.055) / 1.055) ** 2.4
        out.append(round(lin * 255.0))
    return np.array(out, dtype=np.uint8).reshape(c.shape)


@pytest.mark.parametrize("writer, ext", [(write_obj, "obj"), (write_ply, "ply"),
                                         (write_glb, "glb")])
def test_exports_round_trip(tmp_path, writer, ext) -> None:
    v, f = sphere(3)
    v = v + np.array([0.1, -0.2, 0.9])  # no symmetry to hide an axis swap
    rng = np.random.default_rng(0)
    colours = rng.integers(0, 256, size=(len(v), 3), dtype=np.uint8)
    kwargs = {"colour_space": "srgb"} if ext == "glb" else {}
    path = writer(tmp_path / f"mesh.{ext}", v, f, colours, **kwargs)
    assert path.is_file() and sorted(p.name for p in tmp_path.iterdir()) == [f"mesh.{ext}"]
    m = trimesh.load(path, force="mesh", process=False)
    assert len(m.vertices) == len(v)
    np.testing.assert_array_equal(m.faces, f)
    back = np.asarray(m.vertices) @ GLTF_FROM_BODY if ext == "glb" else np.asarray(m.vertices)
    np.testing.assert_allclose(back, v, atol=1e-6)
    np.testing.assert_array_equal(m.visual.vertex_colors[:, :3], colours)


def test_glb_colours_are_linear_by_default(tmp_path) -> None:
    v, f = sphere(2)
    colours = np.random.default_rng(1).integers(0, 256, size=(len(v), 4), dtype=np.uint8)
    write_glb(tmp_path / "lin.glb", v, f, colours)
    m = trimesh.load(tmp_path / "lin.glb", force="mesh", process=False)
    stored = m.visual.vertex_colors
    np.testing.assert_array_equal(stored[:, :3], _srgb_to_linear_u8(colours[:, :3]))
    np.testing.assert_array_equal(stored[:, 3], colours[:, 3])  # alpha is not converted
    assert stored[:, :3].astype(int).sum() < colours[:, :3].astype(int).sum()  # darker
    with pytest.raises(ValueError, match="colour_space"):
        write_glb(tmp_path / "x.glb", v, f, colours, colour_space="rec709")


def test_glb_is_upright_in_gltf_axes_and_float_colours_convert(tmp_path) -> None:
    v = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.0, 1.0]])  # 1 m up (+Z)
    f = np.array([[0, 1, 2]])
    write_glb(tmp_path / "up.glb", v, f, np.array([[1.0, 0.0, 0.0]] * 3))  # 0 and 1: linear too
    m = trimesh.load(tmp_path / "up.glb", force="mesh", process=False)
    np.testing.assert_allclose(m.vertices[2], [0.0, 1.0, 0.0], atol=1e-7)  # glTF +Y up
    assert np.all(m.visual.vertex_colors[:, :3] == [255, 0, 0])
    write_ply(tmp_path / "rgba.ply", v, f, np.full((3, 4), 7, dtype=np.uint8))
    p = trimesh.load(tmp_path / "rgba.ply", process=False)
    np.testing.assert_array_equal(p.visual.vertex_colors, 7)


def test_a_failed_export_leaves_the_old_file(tmp_path) -> None:
    v, f = sphere(1)
    path = write_ply(tmp_path / "m.ply", v, f)
    before = path.read_bytes()
    with pytest.raises(ValueError, match="colours"):
        write_ply(path, v, f, np.zeros((3, 3), dtype=np.uint8))
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        write_obj(tmp_path / "m.obj", v, f, np.full((len(v), 3), 2.0))
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["m.ply"]


# ---------------------------------------------------------------- pictures


def test_overlay_blends_only_over_the_mesh(tmp_path) -> None:
    v, f = sphere(3, 0.5)
    cam = _front_camera(v, size=128)
    frame = _two_colour_image(200)  # any size: the camera is resolution-independent
    out = overlay_image(frame, v, f, cam)
    assert out.shape == frame.shape and out.dtype == np.uint8
    uv = np.mgrid[:200, :200][::-1].transpose(1, 2, 0) + 0.5  # pixel centres (u, v)
    r = np.linalg.norm(uv / 100.0 - 1.0, axis=-1) / cam.scale  # metres from the centre
    np.testing.assert_array_equal(out[r > 0.52], frame[r > 0.52])
    assert np.all(np.any(out[r < 0.45] != frame[r < 0.45], axis=-1))
    path = overlay_png(frame, v, f, cam, tmp_path / "overlay.png")
    np.testing.assert_array_equal(read_image(path), out)


def test_turntable_views_share_a_scale_and_mirror(tmp_path, posed_body) -> None:
    v, f = posed_body
    colours = np.where((v[:, 2] > 0.3)[:, None], RED, BLUE).astype(np.uint8)
    path = turntable_png(v, f, colours, tmp_path / "turntable.png", views=4, size=160)
    img = read_image(path)
    assert img.shape == (160, 4 * 160, 3)
    tiles = [img[:, k * 160:(k + 1) * 160] for k in range(4)]
    bg = np.all(img == np.rint(np.array(TURNTABLE_BACKGROUND) * 255), axis=-1)
    masks = [~bg[:, k * 160:(k + 1) * 160] for k in range(4)]
    assert all(m.sum() > 500 for m in masks)
    # orthographic: the back view's silhouette is the front view's mirrored, same for sides
    for a, b in ((0, 2), (1, 3)):
        mirrored = masks[b][:, ::-1]
        iou = (masks[a] & mirrored).sum() / (masks[a] | mirrored).sum()
        assert iou > 0.95
    # upper body red, legs blue: the colours came through
    top, bottom = tiles[0][:40][masks[0][:40]], tiles[0][-40:][masks[0][-40:]]
    assert np.all(top[:, 0] >= top[:, 2]) and np.all(bottom[:, 2] >= bottom[:, 0])
    cams = turntable_cameras(v, 4, 160)
    assert len({round(c.scale, 12) for c in cams}) == 1
    for c in cams:  # every view holds the whole mesh
        uv = c.to_pixels(v)
        assert uv.min() >= 0 and uv.max() <= 160


def test_textured_obj_writes_its_material_and_image(tmp_path):
    """f v/vt lines over the mesh's own vertices, vt in OBJ's convention (v up), a .mtl
    with map_Kd and the PNG beside; trimesh reads the texture back."""
    import trimesh

    from icon.io import read_image

    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 1.0, 0.0]])
    f = np.array([[0, 1, 2], [1, 3, 2]])
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [0.5, 0.5]])
    uv_faces = np.array([[0, 1, 2], [1, 3, 4]])  # a seam: vertex 2 has two uvs
    texture = np.random.default_rng(0).integers(0, 256, (8, 8, 3), dtype=np.uint8)
    path = write_obj(tmp_path / "m.obj", v, f, uv=uv, uv_faces=uv_faces, texture=texture)
    text = path.read_text()
    assert "mtllib m.mtl" in text and "f 2/2 4/4 3/5" in text and "vt 0.500000 0.500000" in text
    assert text.splitlines()[7] == "vt 0.000000 1.000000"  # uv (0, 0) -> vt (0, 1)
    assert "map_Kd m.png" in (tmp_path / "m.mtl").read_text()
    assert np.array_equal(read_image(tmp_path / "m.png"), texture)
    mesh = trimesh.load(path, process=False, force="mesh")
    assert isinstance(mesh.visual, trimesh.visual.TextureVisuals)
    with pytest.raises(ValueError, match="come together"):
        write_obj(tmp_path / "n.obj", v, f, uv=uv, uv_faces=uv_faces)


# ---------------------------------------------------------------- per-frame texture


def test_projective_texture_keeps_the_image_on_the_front_and_the_colours_behind() -> None:
    """Two charts: the faces towards the camera at their projection in the left half,
    whose texels are the image on the person; the others in the right half, whose texels
    are the vertex colours of the far side as a camera behind would see it."""
    from icon.image import bilinear
    from icon.post.texture import BACK, FRONT, projective_texture

    v, f = sphere(4, 0.5)
    cam = _front_camera(v)
    img = _two_colour_image()
    mask = np.zeros((256, 256), bool)
    mask[np.linalg.norm(np.mgrid[:256, :256] + 0.5 - 128, axis=0) < 80] = True
    # the far side (the body faces -Y) yellow, the near side cyan
    colours = np.where((v[:, 1] > 0)[:, None], (250, 250, 0), (0, 250, 250)).astype(np.uint8)
    tex = projective_texture(v, f, colours, img, mask, cam)
    assert tex.texture.shape == (256, 512, 3) and tex.texture.dtype == np.uint8
    np.testing.assert_array_equal(tex.vertex_map[tex.faces], f)
    assert set(np.unique(tex.chart)) == {FRONT, BACK}
    toward = cam.rotate_normals(v[f].mean(1) / 0.5)[:, 2] > 0.1
    assert np.all(tex.chart[toward] == FRONT) and np.all(tex.chart[~toward & (cam.rotate_normals(
        v[f].mean(1) / 0.5)[:, 2] < -0.1)] == BACK)
    u = tex.uv[tex.faces][..., 0]  # (F, 3)
    assert np.all(u[tex.chart == FRONT] <= 0.5) and np.all(u[tex.chart == BACK] >= 0.5)
    np.testing.assert_array_equal(tex.texture[:, :256][mask], img[mask])
    # a back face's centre, sampled through its uv, has its corners' colours' mean
    back_faces = np.nonzero((tex.chart == BACK) & (v[f][:, :, 1].min(1) > 0.05))[0]
    assert len(back_faces) > 100
    centre_uv = tex.uv[tex.faces[back_faces]].mean(1) * [512, 256]
    sampled = bilinear(tex.texture.astype(np.float64), centre_uv)
    expected = colours[f[back_faces]].astype(np.float64).mean(1)
    assert np.mean(np.abs(sampled - expected).max(1) < 20) > 0.95
    with pytest.raises(ValueError, match="colours"):
        projective_texture(v, f, colours[:-1], img, mask, cam)
    with pytest.raises(ValueError, match="mask"):
        projective_texture(v, f, colours, img, mask[:-1], cam)


def test_textured_glb_holds_the_atlas_and_its_image(tmp_path) -> None:
    import trimesh

    from icon.post.texture import projective_texture

    v, f = sphere(3, 0.5)
    cam = _front_camera(v)
    img = _two_colour_image()
    colours = np.full((len(v), 3), 128, np.uint8)
    tex = projective_texture(v, f, colours, img, np.ones((256, 256), bool), cam)
    path = write_glb(tmp_path / "t.glb", v[tex.vertex_map], tex.faces, uv=tex.uv,
                     texture=tex.texture)
    mesh = trimesh.load(str(path), process=False, force="mesh")
    assert len(mesh.vertices) == len(tex.vertex_map)
    image = np.asarray(mesh.visual.material.baseColorTexture.convert("RGB"))
    np.testing.assert_array_equal(image, tex.texture)
    # trimesh reads uv back in OBJ's convention (v up)
    np.testing.assert_allclose(mesh.visual.uv[:, 1], 1.0 - tex.uv[:, 1], atol=1e-6)
    with pytest.raises(ValueError, match="vertex colours"):
        write_glb(tmp_path / "u.glb", v[tex.vertex_map], tex.faces,
                  colours[tex.vertex_map], uv=tex.uv, texture=tex.texture)
