"""A synthetic avatar dataset: one clothed subject meshed in many poses, with what a camera saw.

The subject (phenotype, skin, hair, outfit) is subject ``subject_index`` of the synthetic
split ``subject_split`` (:mod:`icon.synth.generate`, the same streams as
:func:`~icon.synth.generate.make_subject`), so its clothes are the procedural offset layers
of :class:`~icon.synth.garments.ClothedBody`, anchored to the rest-pose body. It is posed
``train_poses`` times with the poses of split "train" (indices 0, 1, ...: the training pose
families) and, for evaluation, in the held-out poses of ``heldout`` (by default four
"test-fp" poses, fashion families drawn afresh, and four "test-nfp" poses, the families
kick / sitting / dance that no training pose comes from). Each pose is meshed
coarse-to-fine (:func:`~icon.implicit.surface.extract_surface`) at ``resolution``.

Visibility. Every frame also has a camera: an orthographic view (:class:`OrthoCamera`,
framed like the synthetic views) at a yaw drawn uniformly from [0, 2 pi) from the frame's
own stream. A vertex is *visible* if one of its triangles is hit by a ray through a pixel
centre of a ``image_size``^2 front render (:meth:`RayCaster.face_visibility`): what a
reconstruction from that one image would have seen; the rest of the surface it would
have had to guess.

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
from icon.render.camera import OrthoCamera, yaw_view

log = logging.getLogger(__name__)

#: random stream of the frame cameras (independent of the synth streams 1-4)
STREAM_CAMERA = 11
#: NDC margin of the frame cameras: the synthetic views' crop margin of 10 % of the box
CROP_MARGIN_NDC = 1.0 - 1.0 / 1.2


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


def vertex_visibility(vertices: np.ndarray, faces: np.ndarray, camera: OrthoCamera) -> np.ndarray:
    """(V,) bool: the vertex belongs to a triangle seen in the camera's front render.

    Args:
        vertices: (V, 3) float, body frame, metres.
        faces: (F, 3) int.
        camera: maps the body frame to NDC; its ``image_size`` is the render size.
    """
    from icon.render.raycast import RayCaster

    faces = np.asarray(faces, dtype=np.int64)
    caster = RayCaster(vertices, faces, size=camera.image_size)
    seen_faces = caster.face_visibility(caster.render("front", camera))
    seen = np.zeros(len(vertices), dtype=bool)
    seen[faces[seen_faces].reshape(-1)] = True
    return seen


def frame_camera(vertices: np.ndarray, yaw: float, image_size: int) -> OrthoCamera:
    """The camera of a frame: the synthetic views' framing (centred, 10 % crop margin)."""
    return OrthoCamera.fit(vertices, rotation=yaw_view(yaw), image_size=image_size,
                           margin=CROP_MARGIN_NDC)


class SubjectPoser:
    """Meshes one synthetic subject in any pose (the subject half of ``make_subject``).

    Args:
        body: the anny body model.
        split, index, seed: which synthetic subject.
    """

    def __init__(self, body: BodyModel, split: str = "train", index: int = 5, seed: int = 0):
        from icon.synth.garments import Hair, sample_outfit
        from icon.synth.generate import HAIR_STYLES_BUILT, STREAM_HAIR, STREAM_OUTFIT, split_rng
        from icon.synth.subjects import sample_split_subject

        self.body = body
        who = sample_split_subject(split, index, seed=seed, body=body)
        self.subject = who
        self.shape = np.asarray(who.phenotype, dtype=np.float32)
        self.outfit = sample_outfit(split_rng(split, index, seed, STREAM_OUTFIT))
        spec = who.hair
        self.hair = None
        if spec is not None and spec.style in HAIR_STYLES_BUILT:
            self.hair = Hair(style=HAIR_STYLES_BUILT[spec.style], length_m=float(spec.length_m),
                             thickness_m=float(spec.thickness_m),
                             rgb=np.asarray(spec.rgb, dtype=np.float32),
                             seed=int(split_rng(split, index, seed, STREAM_HAIR).integers(2**31)))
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
        from icon.synth.poses import sample_split_pose

        pose = sample_split_pose(self.body, split, index, seed=seed, shape=self.shape)
        return pose.to_params(self.body, self.shape), pose.family

    def mesh(self, params: BodyParams, resolution: int = 160) -> tuple[np.ndarray, np.ndarray]:
        """(V, 3) float32 vertices and (F, 3) int64 faces of the clothed subject in a pose."""
        from icon.implicit.surface import extract_surface
        from icon.synth.garments import ClothedBody

        with torch.no_grad():
            out = self.body(params)
        clothed = ClothedBody(self.body, out.vertices[0].numpy(), self._rest.vertices[0].numpy(),
                              out.joints[0].numpy(), self._rest.joints[0].numpy(),
                              out.joint_transforms[0, 0, :3, :3].numpy(), self.outfit, self.hair,
                              np.asarray(self.subject.skin_rgb))
        lo, hi = clothed.bounds()
        centre, half = (lo + hi) / 2.0, (hi - lo).max() / 2.0  # a cube: isotropic voxels
        surface = extract_surface(clothed.field, centre - half, centre + half,
                                  resolution=resolution, level=0.0, inside="below",
                                  coarse_resolution=coarse_for(resolution))
        return surface.vertices.astype(np.float32), surface.faces.astype(np.int64)


def coarse_for(resolution: int) -> int:
    """The coarse grid of a resolution: halved while even and above 24 (160 -> 20, 128 -> 16)."""
    coarse = resolution
    while coarse % 2 == 0 and coarse > 24:
        coarse //= 2
    return coarse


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
