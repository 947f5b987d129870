"""Garment field: coverage, layering, the leg-bridging volume, anchoring, meshing."""

from __future__ import annotations

import numpy as np
import pytest
import torch
import trimesh

from icon.geometry.surface import extract_surface
from icon.synth.garments import GARMENT_TYPES, PATTERNS, ClothedBody, Hair, Pattern, sample_outfit


def _garment(kind, **kw):
    from icon.synth.garments import Garment

    base = {"thickness_m": 0.006, "loose_m": 0.0, "wrinkle_m": 0.0, "sleeve": 0.0, "hem": 0.0,
            "rise": 0.3, "flare_m": 0.0, "rank": 0, "seed": 0,
            "pattern": Pattern("solid", np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), 0.05,
                               np.array([0, 0, 1.0]), 0)}
    base.update(kw)
    return Garment(kind=kind, **base)


@pytest.fixture(scope="module")
def posed(body):
    p = body.default_params(1)
    j = body.joint_names.index
    p.body_pose[0, j("upperleg01.L")] = torch.tensor([-0.4, 0.0, 0.0])
    with torch.no_grad():
        out, rest = body(p), body(body.default_params(1))
    return out, rest


def _clothed(body, posed, garments, hair=None):
    out, rest = posed
    return ClothedBody(body, out.vertices[0].numpy(), rest.vertices[0].numpy(),
                       out.joints[0].numpy(), rest.joints[0].numpy(),
                       out.joint_transforms[0, 0, :3, :3].numpy(), garments, hair,
                       (0.8, 0.6, 0.5))


def _offset_points(cb, part, dist_m, n=200):
    """Points ``dist_m`` outside the posed body, over vertices of a part."""
    from icon.geometry.mesh import vertex_normals_np

    v = cb.vertices
    normals = vertex_normals_np(v, cb.faces)
    idx = np.flatnonzero(cb.coords.part_mask(part))
    idx = idx[np.linspace(0, len(idx) - 1, n).astype(int)]
    return v[idx] + dist_m * normals[idx], idx


def test_bare_body_is_the_body(body, posed):
    cb = _clothed(body, posed, [])
    pts, _ = _offset_points(cb, "torso", 0.004)
    assert (cb.field(pts) > 0).all()
    inner, _ = _offset_points(cb, "torso", -0.004)
    assert (cb.field(inner) < 0).all()


def test_a_top_covers_the_torso_not_the_legs(body, posed):
    cb = _clothed(body, posed, [_garment("tee", sleeve=0.3, hem=0.05)])
    torso, idx = _offset_points(cb, "torso", 0.003)
    mid = (cb.coords.torso_h[idx] > 0.2) & (cb.coords.torso_h[idx] < 0.8)
    assert (cb.field(torso[mid]) < 0).all()
    legs, _ = _offset_points(cb, "lower_leg_l", 0.003)
    assert (cb.field(legs) > 0).all()
    owner, _ = cb.layer_at(torso[mid])
    assert (owner == 0).all()
    owner, _ = cb.layer_at(legs)
    assert (owner == -1).all()


def test_outer_layer_wins_where_layers_overlap(body, posed):
    tee = _garment("tee", sleeve=0.3, hem=-0.05, rank=0)
    jacket = _garment("jacket", thickness_m=0.015, sleeve=0.95, hem=-0.1, rank=1)
    cb = _clothed(body, posed, [tee, jacket])
    pts, idx = _offset_points(cb, "torso", 0.0)
    mid = (cb.coords.torso_h[idx] > 0.2) & (cb.coords.torso_h[idx] < 0.8)
    owner, _ = cb.layer_at(pts[mid])
    assert (owner == 1).mean() > 0.95


def test_skirt_bridges_the_legs(body, posed):
    out, _ = posed
    names = body.all_joint_names
    j = out.joints[0].numpy()
    knees = 0.5 * (j[names.index("lowerleg01.L")] + j[names.index("lowerleg01.R")])
    between = 0.5 * (j[names.index("upperleg01.L")] + knees)  # mid-thigh, between the legs
    bare = _clothed(body, posed, [_garment("trousers_loose", hem=1.0)])
    skirt = _clothed(body, posed, [_garment("skirt", hem=0.6, flare_m=0.08)])
    assert bare.field(between[None])[0] > 0
    assert skirt.field(between[None])[0] < 0
    lo, hi = skirt.bounds()
    v = out.vertices[0].numpy()
    assert (lo < v.min(0)).all() and (hi > v.max(0)).all()


def test_garments_are_anchored_to_the_body(body, posed):
    """The same rest-pose location is covered the same way in two different poses."""
    tee = _garment("tee", sleeve=0.3, hem=0.1)
    a = _clothed(body, posed, [tee])
    with torch.no_grad():
        other = body(body.canonical_params(1))
    b = ClothedBody(body, other.vertices[0].numpy(), posed[1].vertices[0].numpy(),
                    other.joints[0].numpy(), posed[1].joints[0].numpy(),
                    other.joint_transforms[0, 0, :3, :3].numpy(), [tee], None, (0.8, 0.6, 0.5))
    pa, idx = _offset_points(a, "upper_arm_l", 0.002, n=100)
    from icon.geometry.mesh import vertex_normals_np

    nb = vertex_normals_np(b.vertices, b.faces)
    pb = b.vertices[idx] + 0.002 * nb[idx]
    np.testing.assert_array_equal(a.field(pa) < 0, b.field(pb) < 0)
    assert 0.1 < (a.field(pa) < 0).mean() < 0.9  # the sleeve ends on the upper arm


def test_hair_covers_the_scalp_not_the_face(body, posed):
    hair = Hair("short_cap", 0.0, 0.012, np.array([0.2, 0.1, 0.05]))
    cb = _clothed(body, posed, [], hair)
    out = posed[0]
    kp = body.keypoints(out, "coco17")[0].numpy()
    head = cb.vertices[cb.coords.part_mask("head")]
    crown = head[np.argmax(head[:, 2])] + np.array([0, 0, 0.006])
    nose = kp[0] + np.array([0, -0.006, 0])
    assert cb.field(crown[None])[0] < 0
    assert cb.field(nose[None])[0] > 0


def test_outfits_cover_every_garment_type_and_pattern():
    kinds, patterns = set(), set()
    for seed in range(200):
        outfit = sample_outfit(np.random.default_rng(seed))
        kinds |= {g.kind for g in outfit}
        patterns |= {g.pattern.kind for g in outfit}
        ranks = [g.rank for g in outfit]
        assert ranks == sorted(ranks)
    assert kinds == set(GARMENT_TYPES)
    assert patterns == set(PATTERNS)
    a = sample_outfit(np.random.default_rng(7))
    b = sample_outfit(np.random.default_rng(7))
    assert [g.as_dict() for g in a] == [g.as_dict() for g in b]


def test_meshed_outfit_is_watertight_and_encloses_the_body(body, posed):
    cb = _clothed(body, posed, sample_outfit(np.random.default_rng(3)),
                  Hair("long", 0.3, 0.015, np.array([0.2, 0.1, 0.05])))
    lo, hi = cb.bounds()
    res = extract_surface(cb.field, lo, hi, resolution=96, coarse_resolution=12, level=0.0,
                          inside="below")
    mesh = trimesh.Trimesh(res.vertices, res.faces, process=False)
    assert mesh.is_watertight
    body_mesh = trimesh.Trimesh(cb.vertices, cb.faces, process=False)
    assert mesh.volume > body_mesh.volume
    colors = cb.colors(res.vertices)
    assert colors.shape == (len(res.vertices), 3) and 0 <= colors.min() and colors.max() <= 1


# ---- cloth (drape_outfit) --------------------------------------------------------------
def test_drape_outfit_keeps_the_outfit_and_adds_structure():
    from icon.synth.garments import ACCESSORIES, drape_outfit

    seen = {"collar": 0, "open": 0, "lapel": 0, "pockets": 0, "belt": 0, "cuff": 0, "tuck": 0}
    accessories = set()
    for seed in range(300):
        plain = sample_outfit(np.random.default_rng(seed))
        before = [g.as_dict() for g in plain]
        cloth = drape_outfit(plain, np.random.default_rng(seed + 1000))
        assert [g.as_dict() for g in plain] == before  # the input is left alone
        assert [g.rank for g in cloth] == list(range(len(cloth)))
        kinds = [g.kind for g in cloth]
        assert kinds[-1] == "shoes" or "shoes" not in kinds
        base = {g.kind: g for g in plain}
        for g in cloth:
            if g.kind in base:  # what sample_outfit drew stays, but a tucked hem
                for key in ("thickness_m", "loose_m", "sleeve", "rise", "flare_m", "seed"):
                    assert getattr(g, key) == getattr(base[g.kind], key)
            if g.kind in base and g.kind != "shoes":
                assert g.span_m > 0 and 0 < g.tension <= 1 and g.fold_wavelength_m > 0
        accessories |= set(kinds) & set(ACCESSORIES)
        seen["collar"] += any(g.collar_m > 0 for g in cloth)
        seen["open"] += any(g.open_m > 0 and g.kind != "tie" for g in cloth)
        seen["lapel"] += any(g.lapel_m > 0 for g in cloth)
        seen["pockets"] += any(g.pockets for g in cloth)
        seen["belt"] += any(g.belt_m > 0 for g in cloth)
        seen["cuff"] += any(g.cuff_m > 0 for g in cloth)
        order = [k for k in kinds if k in TOPS_AND_BOTTOMS]
        seen["tuck"] += len(order) == 2 and order[0] in ("tank", "tee", "long_sleeve", "shirt")
    assert accessories == set(ACCESSORIES)
    assert all(n >= 10 for n in seen.values()), seen
    a = drape_outfit(sample_outfit(np.random.default_rng(4)), np.random.default_rng(9))
    b = drape_outfit(sample_outfit(np.random.default_rng(4)), np.random.default_rng(9))
    assert [g.as_dict() for g in a] == [g.as_dict() for g in b]


TOPS_AND_BOTTOMS = ("tank", "tee", "long_sleeve", "shirt", "trousers_tight", "trousers_loose",
                    "shorts", "skirt")


def test_cloth_bridges_the_body_where_an_offset_layer_follows_it(body, posed):
    import dataclasses

    offset = _garment("long_sleeve", thickness_m=0.004, loose_m=0.01, sleeve=0.9, hem=-0.1)
    cloth = dataclasses.replace(offset, tension=1.0, hang_slope=0.2, stretch_slope=0.5,
                                span_m=0.06, sag_m=0.005)
    a, b = _clothed(body, posed, [offset]), _clothed(body, posed, [cloth])
    covered = a.cover[:, 0] > 0.5
    extra = (b.thick[:, 0] - a.thick[:, 0])[covered]
    assert extra.min() > -1e-6  # cloth never dips under the offset layer
    assert np.percentile(extra, 90) > 0.008  # and stands off the body in its hollows
    torso = a.coords.part_mask("torso")[covered]
    assert np.percentile(extra[torso], 50) < 0.01  # most of it still rests on the body


def test_an_open_jacket_shows_the_top_under_it(body, posed):
    tee = _garment("tee", sleeve=0.3, hem=-0.05, rank=0)
    jacket = _garment("jacket", thickness_m=0.015, sleeve=0.95, hem=-0.1, rank=1, open_m=0.1,
                      button_h=0.3, lapel_m=0.06, collar_m=0.04)
    cb = _clothed(body, posed, [tee, jacket])
    c = cb.coords
    chest = c.part_mask("torso") & cb.front & (c.torso_h > 0.6) & (c.torso_h < 0.85)
    centre = chest & (np.abs(c.x) < 0.02)
    side = chest & (np.abs(c.x) > 0.12) & (np.abs(c.x) < 0.18)
    assert cb.cover[centre, 1].max() < 0.5 and cb.cover[centre, 0].min() > 0.5
    assert cb.cover[side, 1].min() > 0.5
    lapel = chest & (np.abs(c.x) > 0.07) & (np.abs(c.x) < 0.09)
    plain = _clothed(body, posed, [tee, _garment("jacket", thickness_m=0.015, sleeve=0.95,
                                                 hem=-0.1, rank=1)])
    assert (cb.thick[lapel, 1] - plain.thick[lapel, 1]).mean() > 0.002  # the fold-over


def test_a_draped_outfit_meshes_watertight(body, posed):
    from icon.synth.garments import drape_outfit

    outfit = drape_outfit(sample_outfit(np.random.default_rng(3)), np.random.default_rng(3))
    cb = _clothed(body, posed, outfit)
    lo, hi = cb.bounds()
    res = extract_surface(cb.field, lo, hi, resolution=96, coarse_resolution=12, level=0.0,
                          inside="below")
    assert trimesh.Trimesh(res.vertices, res.faces, process=False).is_watertight
    v = res.vertices
    assert (v.min(0) > lo).all() and (v.max(0) < hi).all()
