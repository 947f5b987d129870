"""The anny body (Apache-2.0 code, CC0 MakeHuman data inside its wheel) behind :class:`BodyModel`.

anny's own conventions match the project's body frame (metres, Z up, facing -Y, left +X,
pelvis at the origin). Its pose is one 4x4 delta per bone (104 bones, "local-ref":
rotations about axes aligned with the body frame at rest, relative to the parent); the
root delta carries the global orientation and translation. Here only the joints in
:data:`POSABLE_JOINTS` are free; fingers, toes, twist and helper bones stay at rest.

Shape is anny's 6 phenotypes, each in [0, 1]: gender (0 male, 1 female), age (anchors:
0 baby, 1/3 child, 2/3 young adult, 1 old), muscle, weight, height (relative to the age:
at age 0.5, 0 -> 1.12 m, 0.5 -> 1.63 m, 1 -> 2.13 m; at age 2/3, 0.5 -> 1.84 m),
proportions. The default is anny's own, 0.5 everywhere.
"""

from __future__ import annotations

import fcntl
import functools
import math
import os

import numpy as np
import torch

from icon.body.keypoints import COCO17, MEDIAPIPE33
from icon.body.kinematics import ancestor_jumps, forward_kinematics, special_procrustes
from icon.body.model import BodyModel, BodyOutput, BodyParams, lbs
from icon.body.parts import PART_NAMES, labels_from_weights
from icon.io import atomic_path
from icon.paths import anny_cache_dir, warp_cache_dir

DEG = math.pi / 180.0

#: the mean phenotype (gender, age, muscle, weight, height, proportions) of the people the
#: project synthesises (:func:`icon.synth.subjects.sample_subject`, 5,000 draws; a test
#: checks it): adults (age 0.75, where anny's default 0.5 is a teenager's) of average
#: stature (height 0.38), gender, build and proportions in the middle. The body fit can
#: start from it and centre its shape prior on it (``shape_prior_mean: population`` of
#: :class:`icon.hps.fit.FitSettings`; not the default, see there).
POPULATION_SHAPE: tuple[float, ...] = (0.489, 0.746, 0.505, 0.456, 0.381, 0.498)

#: anny bones that carry free rotations, in ``body_pose`` order.
POSABLE_JOINTS: tuple[str, ...] = (
    "spine05", "spine03", "spine01", "neck01", "head",
    "clavicle.L", "clavicle.R", "upperarm01.L", "upperarm01.R",
    "lowerarm01.L", "lowerarm01.R", "wrist.L", "wrist.R",
    "upperleg01.L", "upperleg01.R", "lowerleg01.L", "lowerleg01.R",
    "foot.L", "foot.R",
)  # fmt: skip

# Coarse range of motion, degrees, per axis (x: left-right axis, y: front-back axis,
# z: vertical axis, all at rest) for the LEFT side and the midline. Right-side joints
# are the mirror image (x kept, y and z negated and swapped). Signs, found by posing:
# +x bends the spine forward and the knee backward (flexion), -x swings an arm or leg
# forward, -y raises the left arm sideways and abducts the left leg.
_ROM_DEG: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "spine05": ((-30, 45), (-30, 30), (-35, 35)),
    "spine03": ((-30, 45), (-30, 30), (-35, 35)),
    "spine01": ((-30, 45), (-30, 30), (-35, 35)),
    "neck01": ((-45, 60), (-40, 40), (-70, 70)),
    "head": ((-40, 40), (-30, 30), (-50, 50)),
    "clavicle.L": ((-20, 20), (-25, 20), (-25, 25)),
    "upperarm01.L": ((-160, 70), (-170, 60), (-100, 100)),
    "lowerarm01.L": ((-160, 20), (-60, 60), (-150, 150)),
    "wrist.L": ((-80, 80), (-40, 40), (-80, 80)),
    "upperleg01.L": ((-130, 40), (-70, 30), (-50, 50)),
    "lowerleg01.L": ((0, 150), (-10, 10), (-25, 25)),
    "foot.L": ((-45, 45), (-25, 25), (-30, 30)),
}

#: Canonical pose (a "Da-pose": arms half raised, legs apart) used for canonicalisation.
_CANONICAL_DEG: dict[str, tuple[float, float, float]] = {
    "upperarm01.L": (0.0, -20.0, 0.0),
    "upperleg01.L": (0.0, -15.0, 0.0),
}

# Bone name prefix -> body part (first match wins).
_PART_OF_PREFIX: tuple[tuple[str, str], ...] = (
    ("upperarm", "upper_arm"), ("lowerarm", "lower_arm"), ("wrist", "hand"),
    ("finger", "hand"), ("metacarpal", "hand"), ("upperleg", "upper_leg"),
    ("lowerleg", "lower_leg"), ("foot", "foot"), ("toe", "foot"), ("neck", "head"),
    ("head", "head"), ("eye", "head"),
)  # fmt: skip

# MediaPipe landmarks with no COCO counterpart, as vertex averages. Hand points: the
# centroid of the vertices a finger bone dominates. Face points: vertices nearest to an
# offset from a COCO keypoint in the rest pose (metres, body frame).
_MP_BONE_CENTROID = {
    "left_pinky": "finger5-1.L", "right_pinky": "finger5-1.R",
    "left_index": "finger2-1.L", "right_index": "finger2-1.R",
    "left_thumb": "finger1-2.L", "right_thumb": "finger1-2.R",
}  # fmt: skip
_MP_FACE_OFFSET = {  # name: (COCO anchor, offset xyz)
    "left_eye_inner": ("left_eye", (-0.014, 0.0, 0.0)),
    "left_eye_outer": ("left_eye", (0.016, 0.004, 0.0)),
    "right_eye_inner": ("right_eye", (0.014, 0.0, 0.0)),
    "right_eye_outer": ("right_eye", (-0.016, 0.004, 0.0)),
    "mouth_left": ("nose", (0.024, 0.01, -0.045)),
    "mouth_right": ("nose", (-0.024, 0.01, -0.045)),
}
_MP_FROM_ANNY = {"left_heel": "left_heel", "right_heel": "right_heel",
                 "left_foot_index": "left_big_toe", "right_foot_index": "right_big_toe"}


def _mirror_rom(rom):
    (x, (ylo, yhi), (zlo, zhi)) = rom
    return (x, (-yhi, -ylo), (-zhi, -zlo))


def _rom_for(joint: str):
    if joint in _ROM_DEG:
        return _ROM_DEG[joint]
    return _mirror_rom(_ROM_DEG[joint.replace(".R", ".L")])


def _canonical_for(joint: str) -> tuple[float, float, float]:
    if joint in _CANONICAL_DEG:
        return _CANONICAL_DEG[joint]
    left = _CANONICAL_DEG.get(joint.replace(".R", ".L"))
    if left is None or not joint.endswith(".R"):
        return (0.0, 0.0, 0.0)
    return (left[0], -left[1], -left[2])


def _part_of_bone(bone: str) -> str:
    side = "_l" if bone.endswith(".L") else "_r" if bone.endswith(".R") else ""
    for prefix, part in _PART_OF_PREFIX:
        if bone.startswith(prefix):
            return part + side if part != "head" else "head"
    return "torso"


def _configure_cache() -> None:
    """Point anny and warp at the project's cache (done when a model is built, not on import)."""
    import anny.paths  # lazy: anny takes 1.3 s to import; only building a model needs it

    anny.paths.set_anny_cache_path(anny_cache_dir())
    os.environ.setdefault("WARP_CACHE_PATH", str(warp_cache_dir()))


@functools.cache
def _load_anny_module():
    _configure_cache()
    import anny  # lazy: after _configure_cache, which points anny at the cache

    return anny


def _cache_ready() -> bool:
    return any(anny_cache_dir().rglob("build_compact_model_data_*.safetensors"))


def _build_cache_locked(anny) -> None:
    """Build anny's cache under an exclusive file lock, so that parallel jobs that find it
    missing do not race (the first builds, the others wait and then read it)."""
    folder = anny_cache_dir()
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not _cache_ready():
                anny.Anny()
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)


def setup_cache(prune: bool = True) -> str:
    """Build anny's model cache once (~1 min, ~790 MB peak) and keep only what is needed.

    Run this in set-up, never from parallel jobs (they would race on the same files).
    With ``prune`` the intermediate files (~740 MB) are removed afterwards; only the
    compact model data (~51 MB) is read by later constructions.

    Returns:
        The cache folder.
    """
    anny = _load_anny_module()
    _build_cache_locked(anny)
    folder = anny_cache_dir()
    if prune:
        for path in folder.rglob("*.safetensors"):
            if not path.name.startswith("build_compact_model_data_"):
                path.unlink()
    return str(folder)


class PhenotypeWeights(torch.nn.Module):
    """anny's blend-shape coefficients of its phenotypes, (B, 6) -> (B, C), as its own
    ``_get_phenotype_blendshape_coefficients`` computes them (the same operations on the
    same numbers: bit for bit, gradients too, which a test checks), in a dozen torch
    operations instead of about a hundred: the six exposed phenotypes' linear-interpolation
    weights at once (anchors padded to one length), the hidden ones (race, cup size,
    firmness, at anny's default 0.5) computed once. Forward and backward 3.1 -> 0.7 ms,
    150 times in an image's fit (:meth:`AnnyBody.posed_points`,
    :meth:`AnnyBody.posed_keypoints` and the full forward, which is otherwise anny's).

    Only for anny's compact phenotype blend shapes without local changes or facial
    actions (the model this project builds); :meth:`of` returns None otherwise.
    """

    def __init__(self, model, variations: dict[str, list[str]]):
        super().__init__()
        self.labels = tuple(model.phenotype_labels)
        kw = {"dtype": model.dtype, "device": model.device}
        anchors = [model.anchors[label] for label in self.labels]
        width = max(len(a) for a in anchors)
        padded = torch.stack([torch.cat([a, a[-1] + torch.arange(1, width - len(a) + 1, **kw)])
                              for a in anchors])  # (P, width), increasing
        self.register_buffer("anchors", padded, persistent=False)
        self.register_buffer("lo", padded[:, 0].clone(), persistent=False)
        self.register_buffer("hi", torch.stack([a[-1] for a in anchors]), persistent=False)
        self.register_buffer("top", torch.tensor([len(a) - 1 for a in anchors],
                                                 device=kw["device"]), persistent=False)
        interpolate = _load_anny_module().utils.interpolation.linear_interpolation_coefficients
        half = torch.full((1,), 0.5, **kw)
        race = ("african", "asian", "caucasian")
        race_values = torch.full((1, 3), 0.5, **kw)
        race_weights = race_values / torch.sum(race_values, dim=1, keepdim=True)
        columns = []  # per variation: (feature index, slot) or a constant
        constants = []
        for feature, names in variations.items():
            for slot, name in enumerate(names):
                if feature in self.labels:
                    columns.append((self.labels.index(feature), slot))
                    constants.append(torch.zeros((), **kw))
                elif feature == "race":
                    columns.append(None)
                    constants.append(race_weights[0, race.index(name)])
                else:
                    columns.append(None)
                    w = interpolate(half, model.anchors[feature],
                                    extrapolate=model.extrapolate_phenotypes)
                    constants.append(w[0, slot])
        self.register_buffer("constant", torch.stack(constants), persistent=False)
        self.register_buffer("variable", torch.tensor([c is not None for c in columns]),
                             persistent=False)
        self.register_buffer("source", torch.tensor(
            [c[0] * width + c[1] for c in columns if c is not None]), persistent=False)
        self.register_buffer("mask", model.stacked_phenotype_blend_shapes_mask,
                             persistent=False)
        self.register_buffer("projection", model.phenotype_blendshape_projection,
                             persistent=False)

    @classmethod
    def of(cls, model) -> PhenotypeWeights | None:
        from anny.models.model_data import PHENOTYPE_VARIATIONS  # lazy: anny is loaded

        plain = (model.phenotype_blendshape_projection is not None
                 and not model.facial_action_labels and not model.local_change_labels
                 and not model.extrapolate_phenotypes
                 and set(model.phenotype_labels) <= set(PHENOTYPE_VARIATIONS) - {"race"})
        return cls(model, dict(PHENOTYPE_VARIATIONS)) if plain else None

    def forward(self, phenotype: torch.Tensor) -> torch.Tensor:
        """(B, P) phenotypes (anny's labels, in [0, 1]) -> (B, C) coefficients."""
        b = phenotype.shape[0]
        value = torch.where(phenotype < self.lo, self.lo, phenotype)
        value = torch.where(value > self.hi, self.hi, value)
        a = self.anchors.expand(b, -1, -1).contiguous()
        idx = torch.searchsorted(a, value.contiguous()[..., None], side="left")[..., 0]
        idx = torch.minimum(idx.clamp(min=1), self.top)
        lower = torch.gather(a, 2, (idx - 1)[..., None])[..., 0]
        upper = torch.gather(a, 2, idx[..., None])[..., 0]
        alpha = (value - lower) / (upper - lower)
        weights = torch.zeros(b, *self.anchors.shape, dtype=value.dtype, device=value.device)
        weights = weights.scatter(2, (idx - 1)[..., None], (1.0 - alpha)[..., None])
        weights = weights.scatter(2, idx[..., None], alpha[..., None])
        phens = self.constant.expand(b, -1).clone()
        phens[:, self.variable] = weights.reshape(b, -1)[:, self.source]
        mask = self.mask.unsqueeze(0)
        return torch.prod(phens.unsqueeze(1) * mask + (1 - mask), dim=-1) @ self.projection


#: triangles of :func:`coarse_anny_mesh` (anny's own mesh has 27,420)
COARSE_FACES = 7000


def coarse_anny_mesh(body: AnnyBody) -> tuple[np.ndarray, np.ndarray]:
    """anny's mesh decimated to :data:`COARSE_FACES` triangles on a subset of its own
    vertices: (S,) int64 vertex indices, (F', 3) int64 faces into them.

    Quadric edge collapse (pymeshlab) of the default body in its rest pose, each
    collapse keeping one of the edge's two vertices (no optimal placement), topology and
    orientation preserved, so the coarse mesh stays closed and its vertices are anny's:
    any pose and shape of the body poses it exactly. 27,420 -> 7,000 triangles (13,718
    -> 3,508 vertices); its silhouettes differ from the full mesh's by a fraction of a
    pixel at 256^2 (measured in the tests). Cached beside anny's model data (built in
    set-up; about 0.5 s otherwise), written atomically.
    """
    path = anny_cache_dir() / f"coarse_mesh_{body.num_vertices}_{COARSE_FACES}.npz"
    if path.exists():
        with np.load(path) as data:
            return data["index"], data["faces"]
    import pymeshlab  # lazy: only this builds the coarse mesh, once per cache
    from scipy.spatial import cKDTree  # lazy: as pymeshlab

    with torch.no_grad():
        rest = body(body.default_params(1)).vertices[0].double().cpu().numpy()
    meshes = pymeshlab.MeshSet()
    meshes.add_mesh(pymeshlab.Mesh(rest, body.faces.cpu().numpy()))
    meshes.meshing_decimation_quadric_edge_collapse(
        targetfacenum=COARSE_FACES, optimalplacement=False, preservetopology=True,
        preserveboundary=True, preservenormal=True, planarquadric=False, autoclean=True)
    coarse = meshes.current_mesh()
    distance, index = cKDTree(rest).query(coarse.vertex_matrix())
    if distance.max() > 1e-9 or len(np.unique(index)) != len(index):
        raise RuntimeError("the decimated anny mesh has vertices of its own")
    index, faces = index.astype(np.int64), coarse.face_matrix().astype(np.int64)
    with atomic_path(path) as tmp:
        np.savez(tmp, index=index, faces=faces)
    return index, faces


class AnnyBody(BodyModel):
    """anny as a :class:`BodyModel`. float32 by default; ``dtype=torch.float64`` for tests."""

    name = "anny"
    joint_names = POSABLE_JOINTS
    shape_names = ("gender", "age", "muscle", "weight", "height", "proportions")

    def __init__(self, dtype: torch.dtype = torch.float32, device: str | torch.device = "cpu",
                 skinning: str = "warp_lbs"):
        super().__init__()
        anny = _load_anny_module()
        if not _cache_ready():
            _build_cache_locked(anny)
        model = anny.Anny().to(dtype=dtype, device=device)
        model.set_skinning_method(skinning)
        if tuple(model.phenotype_labels) != self.shape_names:
            raise RuntimeError(f"anny phenotypes changed: {model.phenotype_labels}")
        self._anny = model
        self.all_joint_names = tuple(model.bone_labels)
        self.register_buffer("faces", model.faces.long().clone(), persistent=False)
        self._joint_index = torch.tensor([self.all_joint_names.index(j) for j in POSABLE_JOINTS])
        if 0 in self._joint_index:
            raise RuntimeError("anny's root bone is among the posable joints")
        self._root_and_joints = torch.cat([torch.zeros(1, dtype=torch.long), self._joint_index])

        kw = {"dtype": dtype, "device": device}
        weights = anny.skinning.skinning.dense_bone_weights(
            model.vertex_bone_weights, model.vertex_bone_indices, model.bone_count)
        self.register_buffer("skinning_weights", weights.to(**kw), persistent=False)
        # anny's own default: every phenotype 0.5 (a 1.63 m tall, gender-neutral body)
        self.register_buffer("default_shape", torch.full((6,), 0.5, **kw), persistent=False)
        self.register_buffer("population_shape", torch.tensor(POPULATION_SHAPE, **kw),
                             persistent=False)
        self.register_buffer("shape_lower", torch.zeros(6, **kw), persistent=False)
        self.register_buffer("shape_upper", torch.ones(6, **kw), persistent=False)
        rom = torch.tensor([_rom_for(j) for j in POSABLE_JOINTS], **kw) * DEG  # (J, 3, 2)
        self.register_buffer("pose_lower", rom[..., 0].contiguous(), persistent=False)
        self.register_buffer("pose_upper", rom[..., 1].contiguous(), persistent=False)
        canon = torch.tensor([_canonical_for(j) for j in POSABLE_JOINTS], **kw) * DEG
        self.register_buffer("canonical_pose", canon, persistent=False)

        bone_part = torch.tensor([PART_NAMES.index(_part_of_bone(b))
                                  for b in self.all_joint_names])
        self.register_buffer("bone_part", bone_part, persistent=False)
        self.register_buffer("_part_labels", labels_from_weights(weights, bone_part),
                             persistent=False)
        self._build_keypoint_regressors(anny, model)
        #: set name -> the rest moments of :meth:`posed_keypoints` (made on first use)
        self._moments: dict[str, tuple[torch.Tensor, ...]] = {}
        #: vertex subsets of :meth:`posed_points` (made on first use)
        self._subsets: dict[tuple[int, int], tuple[torch.Tensor, ...]] = {}
        self._coarse: tuple[torch.Tensor, torch.Tensor] | None = None
        self._phenotype_weights = PhenotypeWeights.of(model)
        # the rest bone frames' blend shapes as one (C, J * 3 + J * 9) matrix (heads, then
        # the cross-covariance matrices), and the skeleton of icon.body.kinematics
        self._heads_width = model.template_bone_heads.numel()
        self.register_buffer("_rest_blend", torch.cat(
            [model.bone_heads_blendshapes.flatten(1),
             model.bone_orientation_blendshapes.flatten(1)], 1), persistent=False)
        self.register_buffer("_parents", model.kinematic_chain_indices[3].clone(),
                             persistent=False)
        self._jumps = ancestor_jumps(self._parents.cpu())

    # ------------------------------------------------------------------------------
    def _build_keypoint_regressors(self, anny, model) -> None:
        regressor = anny.KeypointsRegressor.coco(model)
        names = list(regressor.labels)
        dense = regressor.regression_weights
        if dense.shape[1] != self.num_vertices:
            raise RuntimeError("anny COCO regressor is not dense over the vertices")
        by_name = {n: dense[i] for i, n in enumerate(names)}
        self.register_buffer("kp_coco17", torch.stack([by_name[n] for n in COCO17]),
                             persistent=False)

        rest = model()["vertices"][0]
        weights = self.skinning_weights
        mp_rows = []
        for name in MEDIAPIPE33:
            if name in by_name:
                mp_rows.append(by_name[name])
            elif name in _MP_FROM_ANNY:
                mp_rows.append(by_name[_MP_FROM_ANNY[name]])
            elif name in _MP_BONE_CENTROID:
                w = weights[:, self.all_joint_names.index(_MP_BONE_CENTROID[name])]
                w = torch.where(w > 0.5, w, torch.zeros_like(w))
                mp_rows.append(w / w.sum())
            else:
                anchor, offset = _MP_FACE_OFFSET[name]
                target = by_name[anchor] @ rest + torch.tensor(offset, dtype=rest.dtype)
                head = self._part_labels == PART_NAMES.index("head")
                dist = torch.where(head, (rest - target).norm(dim=1), torch.inf)
                row = torch.zeros_like(dist)
                row[dist.argmin()] = 1.0
                mp_rows.append(row)
        self.register_buffer("kp_mediapipe33", torch.stack(mp_rows), persistent=False)
        self._keypoint_regressors = {"coco17": "kp_coco17", "mediapipe33": "kp_mediapipe33"}

    def canonical_params(self, batch_size: int = 1) -> BodyParams:
        params = self.default_params(batch_size)
        params.body_pose = self.canonical_pose.expand(batch_size, -1, -1).clone()
        return params

    def _pose_matrices(self, params: BodyParams) -> torch.Tensor:
        """(B, 104, 4, 4) anny local-ref deltas from our parameters: the rotations of
        :meth:`_joint_rotations` and the root's translation."""
        rot = self._joint_rotations(params)
        out = torch.eye(4, dtype=rot.dtype, device=rot.device).repeat(*rot.shape[:2], 1, 1)
        out[..., :3, :3] = rot
        out[:, 0, :3, 3] = params.transl
        return out

    # ------------------------------------------------------------------------------
    def posed_keypoints(self, params: BodyParams, set_name: str = "coco17") -> torch.Tensor:
        """(B, K, 3) the keypoints of ``set_name`` on the posed body (metres, body frame)
        without the mesh: the same function as ``keypoints(self(params), set_name)``, to
        float rounding, at a third of its cost (forward and backward about 4 against 12
        ms: no blend shapes or skinning of the 13,718 vertices; the fit's landmark-only
        steps need nothing else).

        Each keypoint is a fixed combination of vertices, ``k = sum_v R_kv v_v``, and each
        posed vertex ``v_v = sum_j W_vj T_j [r_v; 1]`` with rest vertex ``r_v = t_v +
        sum_c c_c B_cv`` (template, blend shapes, coefficients). So ``k = sum_j (A_j
        M_kj + b_j a_kj)``, ``T_j = [A_j | b_j]``, with ``a_kj = sum_v R_kv W_vj`` and the
        rest moments ``M_kj = sum_v R_kv W_vj r_v``, linear in the coefficients:
        ``M0_kj + sum_c c_c Mc_ckj``, precomputed once per set for the pairs (k, j) that
        are not zero (:meth:`_keypoint_moments`). The bones' rest and posed frames are
        anny's (its cached-orientation rest model without the vertices, and its
        kinematics, as :meth:`_kinematics` computes them); where anny's rest model is
        another kind, this falls back to the full forward.
        """
        self._check(params)
        if not self._rest_frames_without_vertices():
            return self.keypoints(self(params), set_name)
        coeffs, transforms, _ = self._kinematics(params)
        return self._keypoints_from(coeffs, transforms, set_name)

    def posed_points(self, params: BodyParams, set_name: str, vertex_index: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        """The keypoints of :meth:`posed_keypoints` and the vertices ``vertex_index`` (S,)
        of the posed body, from one pass of anny's kinematics: each vertex is ``sum_j W_vj
        T_j [r_v; 1]`` with its rest position ``r_v = t_v + sum_c c_c B_cv`` (template and
        blend shapes of those vertices alone), anny's linear blend skinning of them. The
        fit's silhouette steps pose the :meth:`coarse_mesh` this way (3,508 vertices
        instead of 13,718)."""
        self._check(params)
        if not self._rest_frames_without_vertices():
            return super().posed_points(params, set_name, vertex_index)
        coeffs, transforms, _ = self._kinematics(params)
        template, shapes, weights = self._vertex_subset(vertex_index)
        rest = template[None] + torch.einsum("bc,cvd->bvd", coeffs, shapes)
        vertices = lbs(rest, weights, transforms)
        return self._keypoints_from(coeffs, transforms, set_name), vertices

    def _kinematics(self, params: BodyParams
                    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """(B, C) anny's blend-shape coefficients, (B, J, 4, 4) its bones' rest-to-posed
        transforms ``bone_pose @ inverse(rest_pose)`` and (B, J, 4, 4) the posed bone
        frames, from its rest bone frames without the vertices (see
        :meth:`_rest_frames_without_vertices`) and its kinematics, both in fewer
        operations than anny's (:mod:`icon.body.kinematics`; the same to float
        rounding, which the tests check)."""
        m = self._anny
        coeffs = self._coefficients(params)
        blend = coeffs @ self._rest_blend
        heads = m.template_bone_heads[None] + blend[:, :self._heads_width].unflatten(
            1, m.template_bone_heads.shape)
        cross = m.bone_template_orientation_matrices[None] + blend[
            :, self._heads_width:].unflatten(1, m.bone_template_orientation_matrices.shape)
        rest = special_procrustes(cross)
        if m.root_identity_orientation:
            rest = torch.cat([torch.eye(3, dtype=rest.dtype, device=rest.device).expand_as(
                rest[:, :1]), rest[:, 1:]], 1)
        transforms, poses = forward_kinematics(
            rest, heads, m.reference_bone_orientations, self._parents, self._jumps,
            self._joint_rotations(params), params.transl)
        return coeffs, transforms, poses

    def _joint_rotations(self, params: BodyParams) -> torch.Tensor:
        """(B, 104, 3, 3) anny's local-ref delta rotations: the root's and the posable
        joints' from our axis-angles, identities elsewhere (one conversion, one
        scatter)."""
        import roma  # lazy: roma takes 1.2 s (torch._dynamo); anny has loaded it by now

        rot = roma.rotvec_to_rotmat(torch.cat([params.global_orient[:, None],
                                               params.body_pose], 1))
        out = torch.eye(3, dtype=rot.dtype, device=rot.device).expand(
            params.batch_size, len(self.all_joint_names), 3, 3).clone()
        out[:, self._root_and_joints.to(rot.device)] = rot
        return out

    def _coefficients(self, params: BodyParams) -> torch.Tensor:
        """(B, C) anny's blend-shape coefficients for our shape parameters, as its own
        forward makes them (from :class:`PhenotypeWeights` where it applies)."""
        m = self._anny
        phenotype = m._parse_parameter_kwargs(params.shape, m.phenotype_labels, 0.5,
                                              "phenotype_kwargs")
        if self._phenotype_weights is not None:
            return self._phenotype_weights(phenotype)
        local = m._parse_parameter_kwargs(None, m.local_change_labels, 0.0,
                                          "local_changes_kwargs")
        facial = m._parse_parameter_kwargs(None, m.facial_action_labels, 0.0,
                                           "facial_actions")
        return m._get_phenotype_blendshape_coefficients(phenotype, local, facial)

    def _inputs(self, params: BodyParams) -> tuple[torch.Tensor, torch.Tensor]:
        """anny's pose input and (B, C) blend-shape coefficients for our parameters, as
        its own forward makes them (its ``get_tensor_inputs``, with the coefficients of
        :meth:`_coefficients`)."""
        return (self._anny.parse_delta_transforms_dict(self._pose_matrices(params)),
                self._coefficients(params))

    def _keypoints_from(self, coeffs: torch.Tensor, transforms: torch.Tensor,
                        set_name: str) -> torch.Tensor:
        kp, bone, m0, mc, a = self._keypoint_moments(set_name)
        moments = (m0[None] + coeffs @ mc).unflatten(1, (-1, 3))  # (B, P, 3)
        t = transforms[:, bone]
        points = (t[..., :3, :3] @ moments[..., None])[..., 0] + t[..., :3, 3] * a[:, None]
        out = points.new_zeros(points.shape[0], len(self.keypoint_regressor(set_name)), 3)
        return out.index_add(1, kp, points)

    def _vertex_subset(self, vertex_index: torch.Tensor):
        """(S, 3) template, (C, S, 3) blend shapes and (S, J) skinning weights of the
        vertices ``vertex_index``, gathered once per index set."""
        key = (vertex_index.numel(), hash(vertex_index.cpu().numpy().tobytes()))
        if key not in self._subsets:
            m, idx = self._anny, vertex_index.to(self.device)
            self._subsets[key] = (m.template_vertices[idx].to(self.dtype),
                                  m.blendshapes[:, idx].to(self.dtype).contiguous(),
                                  self.skinning_weights[idx].contiguous())
        return self._subsets[key]

    def coarse_mesh(self) -> tuple[torch.Tensor, torch.Tensor]:
        """anny's mesh decimated to :data:`COARSE_FACES` triangles on a subset of its own
        vertices (:func:`coarse_anny_mesh`, cached with anny's model data)."""
        if self._coarse is None:
            index, faces = coarse_anny_mesh(self)
            self._coarse = (torch.from_numpy(index).to(self.faces.device),
                            torch.from_numpy(faces).to(self.faces.device))
        return self._coarse

    def _rest_frames_without_vertices(self) -> bool:
        """Whether anny's rest bone frames come without the rest vertices (its
        cached-orientation rest model without a refiner) and its pose is the
        ``local-ref`` parameterisation with reference orientations, as
        :meth:`posed_keypoints` builds them."""
        m = self._anny
        return (m.bone_orientation == "cached" and m.rest_orientation_refiner is None
                and m.pose_parameterization == "local-ref"
                and m.reference_bone_orientations is not None)

    def _keypoint_moments(self, set_name: str):
        """The non-zero (keypoint, bone) pairs of :meth:`posed_keypoints` for
        ``set_name`` (anny's MediaPipe keypoints: 265 of 33 x 104), computed in float64
        on first use: (P,) keypoint and (P,) bone indices, (P * 3,) ``M0``, (C, P * 3)
        ``Mc`` and (P,) ``a``."""
        cache = self._moments
        if set_name not in cache:
            m = self._anny
            regressor = self.keypoint_regressor(set_name).double()
            weights = self.skinning_weights.double()
            template = m.template_vertices.double()
            shapes = m.blendshapes.double()
            k, j, c = regressor.shape[0], weights.shape[1], shapes.shape[0]
            m0 = torch.zeros(k, j, 3, dtype=torch.float64)
            mc = torch.zeros(c, k, j, 3, dtype=torch.float64)
            for row in range(k):
                used = torch.nonzero(regressor[row]).squeeze(1)
                rw = regressor[row, used, None] * weights[used]  # (n, J)
                m0[row] = rw.T @ template[used]
                mc[:, row] = torch.einsum("vj,cvd->cjd", rw, shapes[:, used])
            a = regressor @ weights
            pairs = (a != 0) | (m0 != 0).any(-1) | (mc != 0).any(-1).any(0)
            kp, bone = torch.nonzero(pairs, as_tuple=True)
            kw = {"dtype": self.dtype, "device": self.device}
            cache[set_name] = (kp.to(self.device), bone.to(self.device),
                               m0[kp, bone].flatten().to(**kw),
                               mc[:, kp, bone].flatten(1).to(**kw), a[kp, bone].to(**kw))
        return cache[set_name]

    def _forward(self, params: BodyParams) -> BodyOutput:
        # anny's rest vertices and skinning, with the coefficients and the kinematics of
        # _kinematics: anny's own forward to float rounding (a test checks it); anny's
        # forward itself for rest models that _kinematics does not cover
        m, b = self._anny, params.batch_size
        if self._rest_frames_without_vertices():
            coeffs, transforms, poses = self._kinematics(params)
            rest = m.get_rest_vertices(coeffs)
            vertices = m.get_skinned_vertices(rest.expand(b, -1, -1), transforms)
            return BodyOutput(vertices=vertices, rest_vertices=rest.expand(b, -1, -1),
                              joints=poses[..., :3, 3], joint_transforms=transforms)
        from anny.models.rigged_model import RiggedModelWithLinearBlendShapes  # lazy: anny

        out = RiggedModelWithLinearBlendShapes.forward(m, *self._inputs(params))
        bone_poses, rest_poses = out["bone_poses"], out["rest_bone_poses"]
        transforms = bone_poses @ torch.linalg.inv(rest_poses).expand_as(bone_poses)
        return BodyOutput(vertices=out["vertices"],
                          rest_vertices=out["rest_vertices"].expand(b, -1, -1),
                          joints=bone_poses[..., :3, 3], joint_transforms=transforms)


def example_params(body: AnnyBody) -> BodyParams:
    """A fixed, non-trivial pose (one arm raised, one leg stepping, twisted spine, body
    turned 23 degrees), shared by benchmarks and tests so that they measure the same body."""
    p = body.default_params(1)
    j = body.joint_names.index
    pose = {"upperarm01.L": (-0.5, -0.6, 0.0), "lowerarm01.R": (-0.7, 0.0, 0.2),
            "upperleg01.R": (-0.8, 0.0, 0.0), "lowerleg01.R": (0.8, 0.0, 0.0),
            "spine03": (0.2, 0.1, 0.3)}
    for joint, rotvec in pose.items():
        p.body_pose[0, j(joint)] = torch.tensor(rotvec, dtype=p.body_pose.dtype)
    p.global_orient[0, 2] = 0.4
    return p
