"""Synthetic clothed humans: subjects, their meshes, their rendered views, their shards.

One subject = one anny body (sampled phenotype, skin, hair), one pose (from the split's
pose families), one outfit; its clothed ground-truth mesh is extracted coarse-to-fine from
the garment field (:mod:`icon.synth.garments`, :func:`icon.geometry.surface.extract_surface`)
and shared by its views. Each view is a yaw angle of an orthographic camera framed as the
segmentation stage frames a person (centred, the same margin), rendered at 512^2: RGB over
a random backdrop under a random light (with soft shadows half of the time), the mask, the
clothed normal maps front and back, and the body's normal maps front and back, all in the
conventions of :mod:`icon.render.camera`. Occupancy samples for implicit-function
training are drawn per subject: points near the surface with a small and a large
perturbation, plus uniform points in the subject's box.

Everything is a function of ``(split, index, seed)`` and the settings: the same values
give the same bytes.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
import zlib
from pathlib import Path

import numpy as np
import torch

from icon.body import BodyParams, load_body_model
from icon.geometry.query import MeshQuery
from icon.geometry.surface import extract_surface
from icon.render.camera import OrthoCamera, yaw_view
from icon.render.raycast import RayCaster, interpolate, shade
from icon.segment import CROP_MARGIN, crop_margin_ndc
from icon.synth.garments import ClothedBody, Hair, drape_outfit, sample_outfit
from icon.synth.look import layer_materials, mesh_layers, photo_backdrop, photo_shade
from icon.synth.poses import sample_split_pose
from icon.synth.shards import ShardWriter
from icon.synth.subjects import sample_split_subject

log = logging.getLogger(__name__)

#: bump when the output of the generator changes for the same inputs (version 2 added the
#: ``cloth`` and ``look`` settings; their "offset" / "plain" values give version 1's bytes)
GENERATOR_VERSION = "2"
#: how garments are made: offset layers over the body, or cloth (tension, gravity,
#: folds, structure: :func:`icon.synth.garments.drape_outfit`)
CLOTH_MODELS = ("offset", "drape")
#: how views are lit and shaded: one light, Lambert; or closer to a photograph
#: (:mod:`icon.synth.look`)
LOOKS = ("plain", "photo")
#: hair styles of the subject sampler -> the geometry built for them (bald: none; a
#: ponytail is built as long hair on the back for now)
HAIR_STYLES_BUILT = {"short_cap": "short_cap", "medium": "medium", "long": "long",
                     "ponytail": "long"}
#: independent random streams of one subject
STREAM_OUTFIT, STREAM_VIEWS, STREAM_OCCUPANCY, STREAM_HAIR = 1, 2, 3, 4
#: the cloth of an outfit and the photographic look of the views draw from their own
#: streams, so the offset / plain data stay what they were
STREAM_DRAPE, STREAM_LOOK = 5, 6


@dataclasses.dataclass(frozen=True)
class SynthSettings:
    """What a dataset is made of (recorded in each shard's manifest)."""

    size: int = 512  # image side, pixels
    views: int = 12  # yaw angles per subject (the paper: 36)
    resolution: int = 256  # surface extraction grid
    crop_margin: float = CROP_MARGIN  # bbox side * (1 + 2 margin) = image side
    occ_near: int = 12288  # near-surface occupancy samples (half small, half large sigma)
    occ_uniform: int = 4096  # uniform samples in the subject's box
    sigma_small_m: float = 0.01
    sigma_large_m: float = 0.05
    shadow_prob: float = 0.5
    cloth: str = "drape"  # one of CLOTH_MODELS
    look: str = "photo"  # one of LOOKS

    def __post_init__(self):
        if self.cloth not in CLOTH_MODELS:
            raise ValueError(f"cloth must be one of {CLOTH_MODELS}, got {self.cloth!r}")
        if self.look not in LOOKS:
            raise ValueError(f"look must be one of {LOOKS}, got {self.look!r}")

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


def synthetic_data_arguments(parser) -> None:
    """Add to an ``argparse`` parser the options of a tool that makes synthetic people:
    which garments (``--cloth``) and which look (``--look``); default: the generator's,
    :class:`SynthSettings`."""
    parser.add_argument("--cloth", choices=CLOTH_MODELS, default=None,
                        help="garments: cloth (drape) or offset layers (generator version 1)")
    parser.add_argument("--look", choices=LOOKS, default=None,
                        help="shading: photo, or plain (generator version 1)")


def data_settings(cloth: str | None, look: str | None) -> dict:
    """The :class:`SynthSettings` fields that the options of
    :func:`synthetic_data_arguments` set (None: not given, the generator's default)."""
    return {k: v for k, v in (("cloth", cloth), ("look", look)) if v is not None}


def split_stream_rng(split: str, index: int, seed: int, stream: int) -> np.random.Generator:
    """The random generator of numbered stream ``stream`` (``STREAM_*``) of subject
    ``index`` of ``split``; stable across runs and machines.

    The key is ``SeedSequence([seed, crc32(split), index, stream])``. It is NOT the same
    stream family as :func:`icon.synth.splits.split_kind_rng` (keyed by
    ``sha256(kind/split)``, which draws the pose and the subject of the same sample). The
    two were written apart and hash differently; every generated data set (outfits,
    drapes, hair, views, looks, occupancy samples) depends on this one's exact draws, so
    merging them would change every synthetic subject. Do not unify without regenerating.
    """
    key = zlib.crc32(split.encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence([seed, key, index, stream]))


@dataclasses.dataclass
class Subject:
    """A clothed subject: its body, clothes, mesh (body frame, metres) and metadata."""

    index: int
    params: object  # BodyParams (B = 1)
    body_vertices: np.ndarray  # (V, 3) posed body
    mesh_vertices: np.ndarray  # (Vc, 3) clothed mesh
    mesh_faces: np.ndarray  # (Fc, 3)
    mesh_colors: np.ndarray  # (Vc, 3) uint8
    meta: dict
    mesh_layers: np.ndarray | None = None  # (Vc,) int16 layer of each vertex (-1: skin)
    layer_names: tuple[str, ...] = ()  # the layers' names (garment kinds, hair_*)


def make_subject(body, split: str, index: int, seed: int, settings: SynthSettings) -> Subject:
    """Sample and mesh one clothed subject (see the module docstring)."""
    t0 = time.perf_counter()
    who = sample_split_subject(split, index, seed=seed, body=body)
    pose = sample_split_pose(body, split, index, seed=seed, shape=np.asarray(who.phenotype))
    kw = {"dtype": body.dtype}
    params = BodyParams(
        shape=torch.as_tensor(np.asarray(who.phenotype)[None], **kw),
        global_orient=torch.as_tensor(np.asarray(pose.global_orient)[None], **kw),
        body_pose=torch.as_tensor(np.asarray(pose.body_pose)[None], **kw),
        transl=torch.as_tensor(np.asarray(pose.transl)[None], **kw))
    rest_params = BodyParams(shape=params.shape, global_orient=torch.zeros_like(params.transl),
                             body_pose=torch.zeros_like(params.body_pose),
                             transl=torch.zeros_like(params.transl))
    with torch.no_grad():
        out, rest = body(params), body(rest_params)
    outfit = sample_outfit(split_stream_rng(split, index, seed, STREAM_OUTFIT))
    if settings.cloth == "drape":
        outfit = drape_outfit(outfit, split_stream_rng(split, index, seed, STREAM_DRAPE))
    spec = who.hair
    hair = None
    if spec is not None and spec.style in HAIR_STYLES_BUILT:
        style = HAIR_STYLES_BUILT[spec.style]
        hair = Hair(style=style, length_m=float(spec.length_m), thickness_m=float(spec.thickness_m),
                    rgb=np.asarray(spec.rgb, dtype=np.float32),
                    seed=int(split_stream_rng(split, index, seed, STREAM_HAIR).integers(2**31)))
    clothed = ClothedBody(body, out.vertices[0].numpy(), rest.vertices[0].numpy(),
                          out.joints[0].numpy(), rest.joints[0].numpy(),
                          out.joint_transforms[0, 0, :3, :3].numpy(), outfit, hair,
                          np.asarray(who.skin_rgb))
    lo, hi = _cube(*clothed.bounds())  # isotropic voxels: no direction-dependent facets
    surface = extract_surface(clothed.field, lo, hi, resolution=settings.resolution, level=0.0,
                              inside="below", coarse_resolution=settings.resolution // 8)
    colors = np.clip(np.rint(clothed.colors(surface.vertices) * 255), 0, 255).astype(np.uint8)
    layers = mesh_layers(clothed, surface.vertices) if settings.look == "photo" else None
    meta = {
        "index": index, "split": split, "pose_family": pose.family,
        "phenotype": np.asarray(who.phenotype).tolist(),
        "skin_rgb": np.asarray(who.skin_rgb).tolist(),
        "hair": None if hair is None else {"style": hair.style, "length_m": hair.length_m,
                                           "thickness_m": hair.thickness_m,
                                           "rgb": hair.rgb.tolist()},
        "garments": [g.as_dict() for g in outfit],
        "body_params": {k: v.tolist() for k, v in params.as_numpy().items()},
        "surface_queries": int(surface.queries),
        "mesh_vertices": int(len(surface.vertices)), "mesh_faces": int(len(surface.faces)),
    }  # no timings here: the manifest must not depend on the machine
    log.info("%s subject %d meshed in %.1f s (%d queries)", split, index,
             time.perf_counter() - t0, surface.queries)
    return Subject(index=index, params=params, body_vertices=out.vertices[0].numpy(),
                   mesh_vertices=surface.vertices, mesh_faces=surface.faces,
                   mesh_colors=colors, meta=meta, mesh_layers=layers,
                   layer_names=tuple(clothed.layer_names()))


def _cube(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cube with the same centre as the box [lo, hi] and its largest side."""
    centre, half = (lo + hi) / 2.0, (hi - lo).max() / 2.0
    return centre - half, centre + half


def _backdrop(rng: np.random.Generator, size: int) -> np.ndarray:
    """(size, size, 3) float32 random backdrop: flat, a vertical gradient, or soft blobs."""
    kind = rng.integers(3)
    c1, c2 = rng.uniform(0.1, 0.9, size=(2, 3))
    if kind == 0:
        return np.broadcast_to(c1, (size, size, 3)).astype(np.float32).copy()
    t = np.linspace(0.0, 1.0, size, dtype=np.float32)
    if kind == 1:
        return ((1 - t)[:, None, None] * c1 + t[:, None, None] * c2).repeat(size, 1)
    yy, xx = np.meshgrid(t, t, indexing="ij")
    k = rng.uniform(1.0, 4.0, size=(4, 2))
    phase = rng.uniform(0, 2 * math.pi, size=4)
    s = sum(np.cos(2 * math.pi * (k[i, 0] * xx + k[i, 1] * yy) + phase[i]) for i in range(4))
    a = ((s / 4.0) * 0.5 + 0.5)[..., None]
    return (a * c1 + (1 - a) * c2).astype(np.float32)


def render_views(subject: Subject, body_faces: np.ndarray, settings: SynthSettings,
                 rng: np.random.Generator,
                 look_rng: np.random.Generator | None = None) -> list[tuple[dict, dict]]:
    """Render every view of a subject: a list of (images, metadata) pairs.

    ``rng`` draws the yaws and the plain look's light; ``look_rng`` (required when
    ``settings.look`` is "photo") the photographic look's materials, lights and backdrops,
    so that both looks see a subject from the same yaws.
    """
    photo = settings.look == "photo"
    if photo:
        if look_rng is None or subject.mesh_layers is None:
            raise ValueError("the photo look needs look_rng and the subject's mesh_layers")
        materials = layer_materials(list(subject.layer_names), look_rng)
        texture_seed = int(look_rng.integers(2**31))

    size = settings.size
    clothed = RayCaster(subject.mesh_vertices, subject.mesh_faces, size=size)
    naked = RayCaster(subject.body_vertices, body_faces, size=size)
    albedo_v = subject.mesh_colors.astype(np.float32) / 255.0
    ndc_margin = crop_margin_ndc(settings.crop_margin)
    offset = rng.uniform(0.0, 2.0 * math.pi)
    out = []
    for k in range(settings.views):
        yaw = float((offset + 2.0 * math.pi * k / settings.views) % (2.0 * math.pi))
        camera = OrthoCamera.fit(subject.mesh_vertices, rotation=yaw_view(yaw), image_size=size,
                                 margin=ndc_margin)
        front, back = clothed.render_pair(camera)
        body_front, body_back = naked.render_pair(camera)
        light = np.array([rng.uniform(-0.7, 0.7), rng.uniform(0.0, 0.9), rng.uniform(0.35, 1.0)])
        light /= np.linalg.norm(light)
        ambient = float(rng.uniform(0.3, 0.55))
        shadows = bool(rng.random() < settings.shadow_prob)
        shadow = clothed.shadow(front, light, camera, samples=4, spread=0.08) if shadows else None
        albedo = interpolate(front, subject.mesh_faces, albedo_v)
        background = _backdrop(rng, size)
        if photo:
            person = albedo[front.mask].mean(0) if front.mask.any() else np.full(3, 0.5)
            background = photo_backdrop(look_rng, size, person, _backdrop)
            lit = photo_shade(clothed, front, camera, albedo, subject.mesh_layers, materials,
                              texture_seed, look_rng, shadows=bool(look_rng.random() < 0.7))
            rgb = np.where(front.mask[..., None], lit, background)
            rgb = np.clip(np.rint(rgb * 255), 0, 255).astype(np.uint8)
        else:
            rgb = shade(front, albedo, light, ambient=ambient, shadow=shadow)
            rgb = np.where(front.mask[..., None], rgb,
                           np.rint(background * 255).astype(np.uint8)).astype(np.uint8)
        images = {"rgb": rgb, "mask": front.mask.astype(np.uint8) * 255,
                  "normal_front": front.normal_rgb(), "normal_back": back.normal_rgb(),
                  "body_normal_front": body_front.normal_rgb(),
                  "body_normal_back": body_back.normal_rgb()}
        meta = {"view": k, "yaw": yaw, "camera": camera.as_dict(), "light": light.tolist(),
                "ambient": ambient, "shadows": shadows}
        out.append((images, meta))
    return out


@dataclasses.dataclass
class SyntheticView:
    """One rendered view of a synthetic subject, as the benchmarks and evaluation use it.

    Attributes:
        subject: the :class:`Subject` (ground-truth body ``params``, clothed mesh).
        images: :func:`render_views`'s images (``rgb`` (S, S, 3) uint8, ``mask`` uint8,
            encoded normal maps).
        meta: the view's metadata (yaw, camera, light).
        camera: the view's :class:`~icon.render.camera.OrthoCamera`.
    """

    subject: Subject
    images: dict
    meta: dict
    camera: OrthoCamera

    @property
    def rgb(self) -> np.ndarray:
        """(S, S, 3) uint8 image."""
        return self.images["rgb"]

    @property
    def mask(self) -> np.ndarray:
        """(S, S) bool person mask."""
        return self.images["mask"] > 127


def subject_views(body, split: str, index: int, seed: int = 0,
                  settings: SynthSettings | None = None) -> list[SyntheticView]:
    """Subject ``index`` of ``split`` meshed and rendered in every view of ``settings``
    (default: one 512^2 view), from the same streams as the dataset's shards."""
    settings = settings or SynthSettings(views=1)
    subject = make_subject(body, split, index, seed, settings)
    return [SyntheticView(subject, images, meta, OrthoCamera.from_dict(meta["camera"]))
            for images, meta in render_views(subject, body.faces.numpy(), settings,
                                             split_stream_rng(split, index, seed, STREAM_VIEWS),
                                             split_stream_rng(split, index, seed, STREAM_LOOK))]


def occupancy_samples(subject: Subject, settings: SynthSettings,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(N, 3) float32 points and (N,) bool inside labels for one subject.

    ``occ_near`` points on the surface (area-weighted) displaced by isotropic Gaussian
    noise, half with ``sigma_small_m`` and half with ``sigma_large_m``, then
    ``occ_uniform`` points uniform in the mesh's box grown by ``sigma_large_m``.
    """
    v, f = subject.mesh_vertices.astype(np.float64), subject.mesh_faces
    tri = v[f]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    n = settings.occ_near
    face = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random((2, n))
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], 1)
    pts = (tri[face] * w[..., None]).sum(1)
    sigma = np.where(np.arange(n) < n // 2, settings.sigma_small_m, settings.sigma_large_m)
    pts += rng.normal(size=(n, 3)) * sigma[:, None]
    lo, hi = v.min(0) - settings.sigma_large_m, v.max(0) + settings.sigma_large_m
    uniform = rng.uniform(lo, hi, size=(settings.occ_uniform, 3))
    points = np.concatenate([pts, uniform]).astype(np.float32)
    inside = MeshQuery(v, f).occupancy(points)
    return points, inside


def generate_shard(path: str | Path, *, split: str, shard: int, subjects_per_shard: int,
                   seed: int = 0, settings: SynthSettings | None = None, body=None) -> Path:
    """Write shard ``shard`` of ``split``: subjects ``shard * n .. shard * n + n - 1``."""
    settings = settings or SynthSettings()
    body = body if body is not None else load_body_model("anny")
    writer = ShardWriter(path, {"generator_version": GENERATOR_VERSION, "split": split,
                                "shard": shard, "seed": seed, "settings": settings.as_dict()})
    faces = body.faces.numpy()
    for index in range(shard * subjects_per_shard, (shard + 1) * subjects_per_shard):
        t0 = time.perf_counter()
        subject = make_subject(body, split, index, seed, settings)
        points, inside = occupancy_samples(subject, settings,
                                           split_stream_rng(split, index, seed, STREAM_OCCUPANCY))
        s = writer.add_subject({"mesh_vertices": subject.mesh_vertices.astype(np.float32),
                                "mesh_faces": subject.mesh_faces.astype(np.int32),
                                "mesh_colors": subject.mesh_colors, "occ_points": points,
                                "occ_inside": inside}, subject.meta)
        views = render_views(subject, faces, settings,
                             split_stream_rng(split, index, seed, STREAM_VIEWS),
                             split_stream_rng(split, index, seed, STREAM_LOOK))
        for images, meta in views:
            writer.add_sample(images, dict(meta, subject=s, subject_index=index))
        log.info("%s subject %d: %s, %d views, %.1f s", split, index, subject.meta["pose_family"],
                 len(views), time.perf_counter() - t0)
    return writer.close()
