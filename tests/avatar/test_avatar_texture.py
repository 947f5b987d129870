"""icon.avatar.colour.canonical_texture: the avatar's texture baked from frames' pixels, on
a tiny untrained avatar seen by cameras of known images."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from icon.avatar.animate import canonical_mesh, skin_vertices
from icon.avatar.colour import canonical_texture
from icon.avatar.train import AvatarSettings, build_avatar
from icon.body.anny_body import example_params
from icon.geometry.texture import rasterise_uv, uv_atlas
from icon.render.camera import OrthoCamera, yaw_view

SIZE = 128  # texture and image side
BACK_BLUE = (20, 60, 220)


@pytest.fixture(scope="module")
def scene(body):
    torch.manual_seed(0)
    settings = AvatarSettings(skin_width=16, skin_depth=1, sdf_width=16, sdf_depth=2,
                              sdf_frequencies=2, pose_dim=0, weight_grid_voxel_m=0.08)
    avatar = build_avatar(body, example_params(body).shape, settings)
    v, f, _ = canonical_mesh(avatar, resolution=40)
    params = example_params(body)
    params.shape = avatar.body_shape.to(body.dtype)
    posed = skin_vertices(avatar, v, avatar.transforms(body, params)).astype(np.float64)
    front = OrthoCamera.fit(posed, image_size=SIZE, margin=0.1)
    back = OrthoCamera.fit(posed, rotation=yaw_view(math.pi), image_size=SIZE, margin=0.1)
    return avatar, v, f, uv_atlas(v, f, size=SIZE), params, posed, front, back


def gradient():
    """A known image: red grows to the right, green downwards."""
    rows, cols = np.indices((SIZE, SIZE))
    return np.stack([2 * cols, 2 * rows, np.full_like(rows, 90)], -1).astype(np.uint8)


def texel_pixels(atlas, faces, posed, camera):
    """Each covered texel's point on the posed mesh, projected: (row, col) of the covered
    texels and their (N, 2) image pixels."""
    face_id, bary = rasterise_uv(atlas.uv, atlas.faces, atlas.size)
    covered = face_id >= 0
    points = np.einsum("nk,nkc->nc", bary[covered], posed[faces[face_id[covered]]])
    return covered, camera.to_pixels(points)


def test_seen_texels_are_the_image_where_seen_and_filled_elsewhere(body, scene):
    avatar, v, f, atlas, params, posed, front, _ = scene
    image = gradient()
    everywhere = np.ones((SIZE, SIZE), dtype=bool)
    tex = canonical_texture(avatar, body, v, f, atlas, [(image, everywhere, front, params)])
    assert tex.image.shape == (SIZE, SIZE, 3) and tex.image.dtype == np.uint8
    assert 0.25 < tex.seen_fraction < 0.75  # the front, not the back
    covered, pixels = texel_pixels(atlas, f, posed, front)
    assert np.all(tex.seen <= covered)
    # a seen texel is the image at its point's pixel: the gradient there (bilinear is
    # exact on a linear ramp; 1 level of sRGB rounding)
    seen = tex.seen[covered]
    expected = np.stack([2 * (pixels[:, 0] - 0.5), 2 * (pixels[:, 1] - 0.5)], -1)
    got = tex.image[covered][:, :2].astype(np.float64)
    assert np.abs(got[seen] - expected[seen]).max() <= 1.5
    assert np.all(tex.image[covered][seen, 2] == 90)
    # the back was not seen: filled from the seen texels, so within the image's colours
    assert (~tex.seen & covered).sum() > 0.25 * covered.sum()
    assert np.all(tex.image[..., 2] == 90)


def test_each_texel_takes_the_frame_that_saw_it(body, scene):
    avatar, v, f, atlas, params, posed, front, back = scene
    everywhere = np.ones((SIZE, SIZE), dtype=bool)
    blue = np.broadcast_to(np.array(BACK_BLUE, np.uint8), (SIZE, SIZE, 3)).copy()
    only_front = canonical_texture(avatar, body, v, f, atlas,
                                   [(gradient(), everywhere, front, params)])
    both = canonical_texture(avatar, body, v, f, atlas,
                             [(gradient(), everywhere, front, params),
                              (blue, everywhere, back, params)])
    assert both.seen_fraction > only_front.seen_fraction + 0.2
    # texels the front saw and the back did not: still the front's image
    covered, _ = texel_pixels(atlas, f, posed, front)
    back_only = both.seen & ~only_front.seen
    assert back_only.sum() > 0.2 * covered.sum()
    assert np.all(both.image[back_only] == BACK_BLUE)
    # the cameras look opposite ways: where both saw a texel (near the silhouettes), it
    # takes the frame facing it more squarely; where the front camera faced the surface
    # squarely, the front's colours keep
    face_id, _ = rasterise_uv(atlas.uv, atlas.faces, atlas.size)
    tri = posed[f]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    facing = front.rotate_normals(normal / np.linalg.norm(normal, axis=1, keepdims=True))[:, 2]
    square = only_front.seen & (face_id >= 0) & (facing[face_id] > 0.7)
    kept = np.abs(both.image[square].astype(int) - only_front.image[square]).max(1) <= 1
    assert square.sum() > 0.1 * covered.sum() and kept.mean() > 0.97


def test_the_mask_keeps_the_background_out(body, scene):
    avatar, v, f, atlas, params, _, front, _ = scene
    image = gradient()
    nobody = np.zeros((SIZE, SIZE), dtype=bool)
    tex = canonical_texture(avatar, body, v, f, atlas, [(image, nobody, front, params)])
    assert tex.seen_fraction == 0.0 and not tex.seen.any()
    # the vertex colours are the fallback of the texels no frame saw
    green = np.tile(np.array([[40, 200, 60]], np.uint8), (len(v), 1))
    tex = canonical_texture(avatar, body, v, f, atlas, [(image, nobody, front, params)], green)
    assert np.all(tex.image == (40, 200, 60))
    seen_front = canonical_texture(avatar, body, v, f, atlas,
                                   [(image, ~nobody, front, params)], green)
    unseen = ~seen_front.seen & (rasterise_uv(atlas.uv, atlas.faces, SIZE)[0] >= 0)
    assert unseen.any() and np.all(seen_front.image[unseen] == (40, 200, 60))
    with pytest.raises(ValueError, match="not one of this mesh"):
        canonical_texture(avatar, body, v, f[::-1], atlas, [(image, nobody, front, params)])
