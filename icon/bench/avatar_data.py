"""The avatar benchmark's data set (:mod:`icon.bench.avatar`): one synthetic clothed subject
meshed in many poses, with what a camera saw.

The subject (phenotype, skin, hair, outfit) is subject ``subject_index`` of the synthetic
split ``subject_split`` (:mod:`icon.synth.generate`, the same streams as
:func:`~icon.synth.generate.make_subject`), so its clothes are the procedural offset layers
of :class:`~icon.synth.garments.ClothedBody`, anchored to the rest-pose body. It is posed
``train_poses`` times with the poses of split "train" (indices 0, 1, ...: the training pose
families) and, for evaluation, in the held-out poses of ``heldout`` (by default four
"test-fp" poses, fashion families drawn afresh, and four "test-nfp" poses, the families
kick / sitting / dance that no training pose comes from). Each pose is meshed
coarse-to-fine (:func:`~icon.geometry.surface.extract_surface`) at ``resolution``.

Visibility. Every frame also has a camera: an orthographic view (:class:`OrthoCamera`,
framed like the synthetic views) at a yaw drawn uniformly from [0, 2 pi) from the frame's
own stream. A vertex is *visible* if one of its triangles is hit by a ray through a pixel
centre of a ``image_size``^2 front render (:func:`~icon.render.raycast.vertex_visibility`):
what a reconstruction from that one image would have seen; the rest of the surface it
would have had to guess.

Reconstructions (:func:`reconstructed_frames`). What the per-frame pipeline would have
given for a frame, from that frame's one image: the clothed subject in the frame's pose is
rendered from the frame camera at ``image_size``^2 by the synthetic dataset's renderer
(:func:`~icon.synth.generate.render_views`, one view, vertex colours of the outfit's
:class:`~icon.synth.garments.ClothedBody`, random backdrop and light drawn from the frame's
camera stream, whose first draw is the camera's yaw), the packaged normal networks
predict the clothed normal maps from the image and the body
(:func:`~icon.normals.predict.predict_from_body`), the packaged implicit function meshes
the surface (:func:`~icon.implicit.reconstruct.reconstruct`, the pipeline's 256 grid) and
:func:`~icon.post.clean.clean_mesh` cleans it; its visibility is that of the cleaned mesh
from the same camera (:func:`~icon.render.raycast.vertex_visibility`). The body given to
the networks is the frame's ground-truth body, not a fit, so that what is measured
downstream is what reconstruction (and visibility weighting of it) does, not the body
fit's error.

Everything is a function of the settings: the same settings give the same arrays.
Frames: body frame, metres (:mod:`icon.body.model`).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
import zlib

import numpy as np
import torch

from icon.body.model import BodyModel, BodyParams
from icon.geometry.surface import coarse_resolution_for, extract_surface
from icon.implicit.features import View
from icon.implicit.reconstruct import reconstruct
from icon.implicit.train import load_implicit
from icon.normals.predict import load_normals, predict_from_body
from icon.post.clean import clean_mesh
from icon.render.camera import OrthoCamera, yaw_view
from icon.render.raycast import vertex_visibility
from icon.segment import CROP_MARGIN_NDC
from icon.synth.garments import ClothedBody, Hair, sample_outfit
from icon.synth.generate import (
    HAIR_STYLES_BUILT,
    STREAM_HAIR,
    STREAM_OUTFIT,
    Subject,
    SynthSettings,
    render_views,
    split_stream_rng,
)
from icon.synth.poses import sample_split_pose
from icon.synth.subjects import sample_split_subject

log = logging.getLogger(__name__)

#: random stream of the frame cameras (independent of the synth streams 1-4)
STREAM_CAMERA = 11
#: grid of the reconstructions (the per-frame pipeline's ``reconstruct.resolution``)
RECON_RESOLUTION = 256


@dataclasses.dataclass(frozen=True)
class AvatarDataSettings:
    """What the avatar dataset is made of.

    Attributes:
        subject_split, subject_index: which synthetic subject (phenotype, skin, hair and
            outfit of :func:`~icon.synth.generate.make_subject`). The default, "train" 5,
            wears shorts, a long-sleeved top, shoes and long hair: no garment that bridges
            the legs (skirts, dresses and coats add a volume between the legs, which is
            not attached to one body part and which skinning alone does not animate well).
        train_poses: poses of split "train" (indices 0 .. n - 1).
        heldout: (split, count) pairs of held-out poses (indices 0 .. count - 1 of each).
        resolution: marching-cubes grid of each mesh (20 times a power of two).
        image_size: pixels of the frame camera that decides visibility.
        seed: seed of the synth streams and of the cameras.
    """

    subject_split: str = "train"
    subject_index: int = 5
    train_poses: int = 24
    heldout: tuple[tuple[str, int], ...] = (("test-fp", 4), ("test-nfp", 4))
    resolution: int = 160
    image_size: int = 512
    seed: int = 0

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class AvatarFrame:
    """One posed, meshed frame of the subject.

    Attributes:
        name: "split/index" of its pose.
        family: the pose family.
        params: :class:`BodyParams`, B = 1 (float32, CPU).
        vertices: (V, 3) float32 clothed mesh, body frame, metres.
        faces: (F, 3) int64, counter-clockwise seen from outside.
        visibility: (V,) bool, seen by the frame camera (see the module docstring).
        camera: the frame camera.
    """

    name: str
    family: str
    params: BodyParams
    vertices: np.ndarray
    faces: np.ndarray
    visibility: np.ndarray
    camera: OrthoCamera


@dataclasses.dataclass
class AvatarDataset:
    """One subject in many poses.

    Attributes:
        shape: (S,) float32 body shape coefficients (anny phenotypes).
        train: the training frames.
        heldout: the held-out frames.
        meta: the subject, outfit and settings (plain JSON values).
    """

    shape: np.ndarray
    train: list[AvatarFrame]
    heldout: list[AvatarFrame]
    meta: dict


def frame_camera(vertices: np.ndarray, yaw: float, image_size: int) -> OrthoCamera:
    """The camera of a frame: the synthetic views' framing (centred, the crop margin
    :data:`~icon.segment.CROP_MARGIN_NDC`)."""
    return OrthoCamera.fit(vertices, rotation=yaw_view(yaw), image_size=image_size,
                           margin=CROP_MARGIN_NDC)


class SubjectPoser:
    """Meshes one synthetic subject in any pose (the subject half of ``make_subject``).

    Args:
        body: the anny body model.
        split, index, seed: which synthetic subject.
    """

    def __init__(self, body: BodyModel, split: str = "train", index: int = 5, seed: int = 0):
        self.body = body
        who = sample_split_subject(split, index, seed=seed, body=body)
        self.subject = who
        self.shape = np.asarray(who.phenotype, dtype=np.float32)
        self.outfit = sample_outfit(split_stream_rng(split, index, seed, STREAM_OUTFIT))
        spec = who.hair
        self.hair = None
        if spec is not None and spec.style in HAIR_STYLES_BUILT:
            self.hair = Hair(style=HAIR_STYLES_BUILT[spec.style], length_m=float(spec.length_m),
                             thickness_m=float(spec.thickness_m),
                             rgb=np.asarray(spec.rgb, dtype=np.float32),
                             seed=int(split_stream_rng(split, index, seed, STREAM_HAIR)
                                      .integers(2**31)))
        rest = BodyParams(shape=torch.as_tensor(self.shape[None], dtype=body.dtype),
                          global_orient=torch.zeros(1, 3, dtype=body.dtype),
                          body_pose=torch.zeros(1, body.num_joints, 3, dtype=body.dtype),
                          transl=torch.zeros(1, 3, dtype=body.dtype))
        with torch.no_grad():
            self._rest = body(rest)

    def meta(self) -> dict:
        return {"phenotype": self.shape.tolist(),
                "skin_rgb": np.asarray(self.subject.skin_rgb).tolist(),
                "hair": None if self.hair is None else self.hair.style,
                "garments": [g.kind for g in self.outfit]}

    def params_for(self, split: str, index: int, seed: int = 0) -> tuple[BodyParams, str]:
        """Pose ``index`` of ``split`` fitted to this subject, and its family."""
        pose = sample_split_pose(self.body, split, index, seed=seed, shape=self.shape)
        return pose.to_params(self.body, self.shape), pose.family

    def clothed(self, params: BodyParams):
        """The subject in a pose: its :class:`~icon.synth.garments.ClothedBody` (field and
        colours) and the (V, 3) float32 posed naked body, body frame, metres."""
        with torch.no_grad():
            out = self.body(params)
        clothed = ClothedBody(self.body, out.vertices[0].numpy(), self._rest.vertices[0].numpy(),
                              out.joints[0].numpy(), self._rest.joints[0].numpy(),
                              out.joint_transforms[0, 0, :3, :3].numpy(), self.outfit, self.hair,
                              np.asarray(self.subject.skin_rgb))
        return clothed, out.vertices[0].numpy()

    def mesh(self, params: BodyParams, resolution: int = 160) -> tuple[np.ndarray, np.ndarray]:
        """(V, 3) float32 vertices and (F, 3) int64 faces of the clothed subject in a pose."""
        clothed, _ = self.clothed(params)
        lo, hi = clothed.bounds()
        centre, half = (lo + hi) / 2.0, (hi - lo).max() / 2.0  # a cube: isotropic voxels
        surface = extract_surface(clothed.field, centre - half, centre + half,
                                  resolution=resolution, level=0.0, inside="below",
                                  coarse_resolution=coarse_resolution_for(resolution))
        return surface.vertices.astype(np.float32), surface.faces.astype(np.int64)


def _camera_rng(settings: AvatarDataSettings, split: str, index: int) -> np.random.Generator:
    key = zlib.crc32(split.encode("utf-8"))
    return np.random.default_rng(np.random.SeedSequence(
        [settings.seed, key, index, STREAM_CAMERA]))


def make_frame(poser: SubjectPoser, split: str, index: int,
               settings: AvatarDataSettings) -> AvatarFrame:
    """Pose, mesh and look at one frame."""
    t0 = time.perf_counter()
    params, family = poser.params_for(split, index, settings.seed)
    vertices, faces = poser.mesh(params, settings.resolution)
    yaw = float(_camera_rng(settings, split, index).uniform(0.0, 2.0 * math.pi))
    camera = frame_camera(vertices, yaw, settings.image_size)
    visible = vertex_visibility(vertices, faces, camera)
    log.info("avatar frame %s/%d (%s): %d vertices, %.0f %% visible, %.1f s", split, index,
             family, len(vertices), 100.0 * visible.mean(), time.perf_counter() - t0)
    return AvatarFrame(name=f"{split}/{index}", family=family, params=params,
                       vertices=vertices, faces=faces, visibility=visible, camera=camera)


def make_avatar_dataset(body: BodyModel, settings: AvatarDataSettings | None = None
                        ) -> AvatarDataset:
    """Mesh the subject of ``settings`` in its training and held-out poses."""
    settings = settings or AvatarDataSettings()
    poser = SubjectPoser(body, settings.subject_split, settings.subject_index, settings.seed)
    train = [make_frame(poser, "train", i, settings) for i in range(settings.train_poses)]
    heldout = [make_frame(poser, split, i, settings)
               for split, count in settings.heldout for i in range(count)]
    meta = dict(poser.meta(), settings=settings.as_dict(),
                subject=f"{settings.subject_split}/{settings.subject_index}")
    return AvatarDataset(shape=poser.shape, train=train, heldout=heldout, meta=meta)


# ---------------------------------------------------------------- reconstructions
@dataclasses.dataclass
class ReconstructedFrame:
    """What the per-frame pipeline reconstructs of one frame from its one image.

    Attributes:
        name: "split/index" of the frame's pose.
        vertices: (V, 3) float32 cleaned reconstruction, body frame, metres.
        faces: (F, 3) int64, counter-clockwise seen from outside.
        visibility: (V,) bool, seen by the frame camera
            (:func:`~icon.render.raycast.vertex_visibility`).
        rgb: (H, W, 3) uint8 the image it was reconstructed from (H = W = ``image_size``).
        mask: (H, W) bool the person's mask of that image.
        seconds: wall-clock of each step ("render", "normals", "reconstruct", "clean",
            "visibility").
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    visibility: np.ndarray
    rgb: np.ndarray
    mask: np.ndarray
    seconds: dict


def _split_index(frame: AvatarFrame) -> tuple[str, int]:
    split, index = frame.name.rsplit("/", 1)
    return split, int(index)


def render_frame(poser: SubjectPoser, frame: AvatarFrame,
                 settings: AvatarDataSettings) -> tuple[np.ndarray, np.ndarray]:
    """The image of a frame: ``(rgb (H, W, 3) uint8, mask (H, W) bool)``, H = W = the frame
    camera's ``image_size``.

    The frame's clothed mesh, coloured by its outfit, rendered by
    :func:`~icon.synth.generate.render_views` (one view) with the frame's camera stream:
    that stream's first draw is both the frame camera's yaw and the view's yaw, so the
    render's camera is the frame camera (checked); backdrop, light and shadows follow from
    the same stream.

    Raises:
        RuntimeError: the render's camera is not the frame camera.
    """
    split, index = _split_index(frame)
    clothed, body_vertices = poser.clothed(frame.params)
    colours = np.clip(np.rint(clothed.colors(frame.vertices) * 255), 0, 255).astype(np.uint8)
    subject = Subject(index=index, params=frame.params, body_vertices=body_vertices,
                      mesh_vertices=frame.vertices, mesh_faces=frame.faces,
                      mesh_colors=colours, meta={})
    view = SynthSettings(size=frame.camera.image_size, views=1, cloth="offset", look="plain")
    (images, meta), = render_views(subject, poser.body.faces.numpy(), view,
                                   _camera_rng(settings, split, index))
    camera = OrthoCamera.from_dict(meta["camera"])
    if not (np.allclose(camera.rotation, frame.camera.rotation, atol=1e-9)
            and np.isclose(camera.scale, frame.camera.scale)
            and np.allclose(camera.translation, frame.camera.translation, atol=1e-9)):
        raise RuntimeError(f"{frame.name}: the render's camera is not the frame camera")
    return images["rgb"], images["mask"] > 127


def reconstruct_from_image(rgb: np.ndarray, mask: np.ndarray, body_vertices: np.ndarray,
                           body_faces: np.ndarray, camera: OrthoCamera, normals, implicit, *,
                           resolution: int = RECON_RESOLUTION, clean=None,
                           seconds: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The per-frame chain after the body: clothed normals, implicit surface, cleaning.

    Args:
        rgb: (H, W, 3) uint8 image; mask: (H, W) bool person mask (H = W, a multiple of 32).
        body_vertices: (V, 3) posed body, body frame, metres; body_faces: (F, 3) int.
        camera: body frame -> NDC of the image.
        normals: a :class:`~icon.normals.model.NormalPair`
            (:func:`~icon.normals.predict.load_normals`).
        implicit: an :class:`~icon.implicit.model.ImplicitMLP`
            (:func:`~icon.implicit.train.load_implicit`).
        resolution: the implicit surface's grid.
        clean: :class:`~icon.post.clean.CleanSettings` (None: the defaults).
        seconds: if given, filled with the wall-clock of "normals", "reconstruct", "clean".

    Returns:
        (V', 3) float32 vertices (body frame, metres) and (F', 3) int64 faces of the cleaned
        surface (empty if the implicit function found none).
    """
    seconds = {} if seconds is None else seconds
    t0 = time.perf_counter()
    front, back = predict_from_body(normals, rgb, mask, body_vertices, body_faces, camera)
    t1 = time.perf_counter()
    raw = reconstruct(implicit, body_vertices, body_faces, View(camera, front, back),
                      resolution=resolution)
    t2 = time.perf_counter()
    if len(raw.faces) == 0:
        vertices, faces = np.zeros((0, 3), np.float32), np.zeros((0, 3), np.int64)
    else:
        result = clean_mesh(raw.vertices, raw.faces, clean)
        vertices = np.asarray(result.vertices, dtype=np.float32)
        faces = np.asarray(result.faces, dtype=np.int64)
    seconds.update(normals=t1 - t0, reconstruct=t2 - t1, clean=time.perf_counter() - t2)
    return vertices, faces


def reconstruct_frame_from_image(poser: SubjectPoser, frame: AvatarFrame,
                                 settings: AvatarDataSettings, normals, implicit, *,
                                 resolution: int = RECON_RESOLUTION,
                                 clean=None) -> ReconstructedFrame:
    """One frame as the per-frame pipeline sees it (see the module docstring): its image
    (:func:`render_frame`), then :func:`reconstruct_from_image` from the frame's
    ground-truth body, then the visibility of the result from the frame camera.

    Raises:
        ValueError: the implicit function found no surface.
    """
    t0 = time.perf_counter()
    rgb, mask = render_frame(poser, frame, settings)
    seconds = {"render": time.perf_counter() - t0}
    with torch.no_grad():
        body_vertices = poser.body(frame.params).vertices[0].numpy()
    vertices, faces = reconstruct_from_image(rgb, mask, body_vertices,
                                             poser.body.faces.numpy(), frame.camera, normals,
                                             implicit, resolution=resolution, clean=clean,
                                             seconds=seconds)
    if len(faces) == 0:
        raise ValueError(f"{frame.name}: the implicit function found no surface")
    t1 = time.perf_counter()
    visible = vertex_visibility(vertices, faces, frame.camera)
    seconds["visibility"] = time.perf_counter() - t1
    log.info("reconstructed %s: %d vertices, %.0f %% visible, %.1f s", frame.name,
             len(vertices), 100.0 * visible.mean(), sum(seconds.values()))
    return ReconstructedFrame(name=frame.name, vertices=vertices, faces=faces,
                              visibility=visible, rgb=rgb, mask=mask,
                              seconds={k: round(v, 3) for k, v in seconds.items()})


def reconstructed_frames(body: BodyModel, dataset: AvatarDataset,
                         frames: list[AvatarFrame] | None = None, *, normals=None,
                         implicit=None, resolution: int = RECON_RESOLUTION,
                         clean=None) -> list[ReconstructedFrame]:
    """:func:`reconstruct_frame_from_image` of each of ``frames`` (default: the dataset's
    training frames), one image each.

    Args:
        body: the anny body model the dataset was made with.
        dataset: from :func:`make_avatar_dataset` (its ``meta["settings"]`` name the subject
            and the camera streams).
        normals, implicit: the networks (None: the packaged ones).
        resolution, clean: as :func:`reconstruct_from_image`.
    """
    raw = dict(dataset.meta["settings"])
    raw["heldout"] = tuple(tuple(pair) for pair in raw["heldout"])
    settings = AvatarDataSettings(**raw)
    poser = SubjectPoser(body, settings.subject_split, settings.subject_index, settings.seed)
    normals = normals if normals is not None else load_normals()
    implicit = implicit if implicit is not None else load_implicit()
    frames = dataset.train if frames is None else frames
    return [reconstruct_frame_from_image(poser, frame, settings, normals, implicit,
                                         resolution=resolution, clean=clean)
            for frame in frames]
