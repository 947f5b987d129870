"""Avatar training (resumable, seeded) and animation, on tiny problems."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from icon.avatar.animate import (
    load_avatar,
    pose_avatar,
    render_sequence,
    save_avatar,
    skin_vertices,
    turntable_png,
)
from icon.avatar.train import AvatarSettings, build_avatar, sample_mesh, train_avatar
from icon.body.model import BodyParams

TINY = AvatarSettings(points_per_frame=256, skin_steps=4, skin_frames_per_step=2,
                      skin_points_per_step=64, skin_width=16, skin_depth=1,
                      shape_steps=4, shape_frames_per_step=2, shape_points_per_step=64,
                      sdf_width=16, sdf_depth=2, sdf_frequencies=2, pose_dim=4,
                      weight_grid_voxel_m=0.08, log_every=2, checkpoint_every=2)


@pytest.fixture(scope="module")
def frames(body):
    """Two frames whose 'clothed meshes' are the naked body, half of each seen."""
    from icon.body.anny_body import example_params

    params = [body.default_params(1), example_params(body)]
    faces = body.faces.numpy()
    meshes, vis = [], []
    for p in params:
        with torch.no_grad():
            v = body(p).vertices[0].numpy()
        meshes.append((v, faces))
        vis.append(v[:, 1] < np.median(v[:, 1]))  # the front half (the body faces -Y)
    return meshes, params, vis


def test_sample_mesh_interpolates_visibility():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float64)
    f = np.array([[0, 1, 2]])
    pts, nrm, vis = sample_mesh(v, f, np.array([True, True, False]), 500,
                                np.random.default_rng(0))
    assert np.allclose(nrm, [0, 0, 1], atol=1e-6)
    assert np.allclose(vis, 1.0 - pts[:, 1], atol=1e-5)  # barycentric weight of vertex 2 = y


def test_untrained_avatar_poses_as_the_body(body, frames, tmp_path):
    """g = 0 at initialisation: the avatar is the canonical body, skinned by the body's
    weights; posed, it must be the posed body (up to the grid's resolution)."""
    from icon.metrics.surface import surface_metrics

    meshes, params, _ = frames
    avatar = build_avatar(body, params[1].shape, TINY)
    mesh = pose_avatar(avatar, body, params[1], resolution=80)
    assert len(mesh.faces) > 1000 and mesh.vertices.shape == mesh.canonical_vertices.shape
    m = surface_metrics(meshes[1], (mesh.vertices, mesh.faces), n=4000)
    assert m.chamfer_cm < 1.0  # 80^3 grid over a ~2 m cube: 2.5 cm voxels
    # the unrefined forward weights skin the canonical body onto the posed body
    from icon.avatar.canonical import canonical_body

    verts_c = canonical_body(body, params[1].shape).vertices[0].numpy()
    posed = skin_vertices(avatar, verts_c, avatar.transforms(body, params[1]), refined=False)
    assert float(np.linalg.norm(posed - meshes[1][0], axis=1).mean()) < 0.005
    # pictures
    gif = render_sequence([(mesh.vertices, mesh.faces), meshes[0]], tmp_path / "s.gif", size=64)
    png = turntable_png(mesh.vertices, mesh.faces, tmp_path / "t.png", views=3, size=64)
    assert gif.stat().st_size > 0
    from icon.io import read_image

    assert read_image(png).shape == (64, 192, 3)


def test_save_and_load_avatar_round_trip(body, frames, tmp_path):
    _, params, _ = frames
    avatar = build_avatar(body, params[0].shape, TINY)
    torch.nn.init.normal_(avatar.shape.net[-1].weight, std=0.01)
    save_avatar(avatar, tmp_path / "a.pt")
    again = load_avatar(tmp_path / "a.pt")
    x = torch.rand(1, 50, 3) - 0.5
    pose = torch.randn(1, body.num_joints, 9)
    with torch.no_grad():
        assert torch.equal(avatar.shape(x, pose), again.shape(x, pose))
        assert torch.equal(avatar.skinning.forward_weights(x)[0],
                           again.skinning.forward_weights(x)[0])


def test_training_resumes_to_the_same_parameters(body, frames, tmp_path):
    meshes, params, vis = frames
    full = train_avatar(meshes, params, vis, tmp_path / "full", TINY, body=body)
    assert (tmp_path / "full" / "loss_curve.png").exists()
    assert (tmp_path / "full" / "history.jsonl").read_text().count("\n") == 4
    # interrupted in stage 1 and again in stage 2, then finished
    assert train_avatar(meshes, params, vis, tmp_path / "cut", TINY, body=body,
                        stop_after=3) is None
    assert train_avatar(meshes, params, vis, tmp_path / "cut", TINY, body=body,
                        stop_after=3) is None
    resumed = train_avatar(meshes, params, vis, tmp_path / "cut", TINY, body=body)
    a, b = full.state_dict(), resumed.state_dict()
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    # the trained avatar changed something, and was saved: the same bytes from the
    # interrupted run (avatar.pt holds no timings)
    saved = load_avatar(tmp_path / "full" / "avatar.pt").state_dict()
    assert all(torch.equal(saved[k], a[k]) for k in a)
    assert (tmp_path / "full" / "avatar.pt").read_bytes() == \
        (tmp_path / "cut" / "avatar.pt").read_bytes()
    fresh = build_avatar(body, params[0].shape, TINY)
    assert not torch.equal(fresh.shape.net[-1].weight, full.shape.net[-1].weight)
    # other settings: refuse to resume
    with pytest.raises(ValueError, match="other settings"):
        train_avatar(meshes, params, vis, tmp_path / "cut",
                     dataclasses.replace(TINY, shape_steps=5), body=body)


def test_train_avatar_checks_its_inputs(body, frames, tmp_path):
    meshes, params, vis = frames
    with pytest.raises(ValueError, match="one of each per frame"):
        train_avatar(meshes, params[:1], vis, tmp_path, TINY, body=body)
    with pytest.raises(ValueError, match="visibility must be"):
        train_avatar(meshes, params, [vis[0][:10], vis[1]], tmp_path, TINY, body=body)
    batched = BodyParams(*(torch.cat([getattr(p, f.name) for p in params])
                           for f in dataclasses.fields(BodyParams)))
    assert train_avatar(meshes, batched, vis, tmp_path, TINY, body=body, stop_after=1) is None


def test_consensus_support_counts_the_other_frames():
    from icon.avatar.train import consensus_support

    plane = np.stack(np.meshgrid(np.linspace(0, 0.2, 11), np.linspace(0, 0.2, 11)),
                     -1).reshape(-1, 2)
    surface = np.concatenate([plane, np.zeros((len(plane), 1))], 1)
    flap = np.array([[0.1, 0.1, 0.08]])  # an artefact only frame 0 has
    frames = [np.concatenate([surface, flap]), surface + 0.003, surface - 0.003]
    valid = [np.ones(len(f), bool) for f in frames]
    support = consensus_support(frames, valid, radius_m=0.02)
    assert np.allclose(support[0][:-1], 1.0) and support[0][-1] == 0.0
    assert np.allclose(support[1], 1.0) and np.allclose(support[2], 1.0)
    # points that are not valid are no one's neighbours
    valid[1][:] = False
    assert np.allclose(consensus_support(frames, valid, 0.02)[0][:-1], 0.5)


def _square_camera(size: int = 64):
    from icon.render.camera import OrthoCamera

    return OrthoCamera(rotation=np.eye(3), scale=1.0, translation=np.zeros(3), image_size=size)


def test_outside_masks_reads_the_mask_beyond_a_margin():
    from icon.avatar.train import outside_masks, silhouettes_from_masks

    camera = _square_camera()
    mask = np.zeros((64, 64), dtype=bool)
    mask[16:48, 16:48] = True
    sil = silhouettes_from_masks([camera], [mask])

    def at(u: float, v: float) -> list[float]:  # the body-frame point seen at pixel (u, v)
        return [u / 32.0 - 1.0, 1.0 - v / 32.0, 0.3]

    pts = torch.tensor([[at(32.5, 32.5),    # inside
                         at(48.5, 32.5),    # 1 px beside the mask: within the margin
                         at(50.5, 32.5),    # 3 px beside it
                         at(32.5, 5.5),     # 11 px above it
                         at(80.0, 32.5)]])  # outside the image
    got = outside_masks(sil, torch.tensor([0]), pts, margin_px=1.0)
    assert got.tolist() == [[False, False, True, True, True]]
    assert outside_masks(sil, torch.tensor([0]), pts, margin_px=0.0).tolist() == \
        [[False, True, True, True, True]]
    with pytest.raises(ValueError, match="its camera's image"):
        silhouettes_from_masks([camera], [mask[:32]])
    with pytest.raises(ValueError, match="empty"):
        silhouettes_from_masks([camera], [np.zeros_like(mask)])


def test_silhouette_loss_counts_the_inside_of_the_outside_points():
    from icon.avatar.shape import silhouette_loss

    f = torch.tensor([[-0.01, 0.02, -0.03, -0.05]], requires_grad=True)
    outside = torch.tensor([[True, True, True, False]])
    loss = silhouette_loss(f, outside)
    assert loss.item() == pytest.approx((0.01 + 0.03) / 3)
    loss.backward()
    assert torch.allclose(f.grad, torch.tensor([[-1 / 3, 0.0, -1 / 3, 0.0]]))
    assert silhouette_loss(f, torch.zeros_like(outside)).item() == 0.0


def test_the_masks_keep_the_avatar_out_of_the_background(body, frames, tmp_path):
    """Meshes whose unseen back is 4 cm fatter than the body (a frame's guess), masks of
    the body itself: trained with the masks, the avatar spills less over them."""
    import trimesh

    from icon.avatar.train import outside_masks, silhouettes_from_masks
    from icon.render.camera import OrthoCamera, yaw_view
    from icon.render.raycast import RayCaster

    _, params, vis = frames
    faces = body.faces.numpy()
    guessed, cameras, masks = [], [], []
    for p, seen in zip(params, vis, strict=True):
        with torch.no_grad():
            v = body(p).vertices[0].numpy()
        n = trimesh.Trimesh(v, faces, process=False).vertex_normals
        guessed.append((v + 0.04 * n * (~seen)[:, None], faces))
        camera = OrthoCamera.fit(v, rotation=yaw_view(0.0), image_size=128)
        cameras.append(camera)
        masks.append(RayCaster(v, faces, size=128).render("front", camera).mask)
    sil = silhouettes_from_masks(cameras, masks)
    settings = dataclasses.replace(TINY, shape_steps=60, shape_lr=1e-2, sdf_width=32,
                                   shape_points_per_step=256, points_per_frame=2048,
                                   checkpoint_every=1000)
    spill, outside = {}, {}
    for weight in (0.0, 1000.0):
        avatar = train_avatar(guessed, params, vis, tmp_path / str(weight),
                              dataclasses.replace(settings, silhouette_weight=weight),
                              body=body, silhouettes=sil)
        mesh = pose_avatar(avatar, body, params[1], resolution=80)
        seen = RayCaster(mesh.vertices, mesh.faces, size=128).render("front", cameras[1]).mask
        spill[weight] = int((seen & ~masks[1]).sum())
        outside[weight] = float(outside_masks(sil, torch.tensor([1]),
                                              torch.from_numpy(mesh.vertices[None]).float(),
                                              0.0).float().mean())
    assert spill[1000.0] < 0.5 * spill[0.0]  # measured 632 -> 29 pixels
    assert outside[1000.0] < 0.5 * outside[0.0]  # 36 % -> 11 % of the vertices
    with pytest.raises(ValueError, match="1 masks for 2 frames"):
        train_avatar(guessed, params, vis, tmp_path / "x", settings, body=body,
                     silhouettes=silhouettes_from_masks(cameras[:1], masks[:1]))
