"""The interface every parametric body implements, and what is shared between backends.

Body frame (all backends): metres, Z up, the body faces -Y, the subject's left is +X,
pelvis at the origin in the rest pose. Cameras (:mod:`icon.render.camera`) map this frame
to image space.

Parameters (:class:`BodyParams`), batched over B:

- ``shape``: (B, S) backend shape coefficients (anny: its 6 phenotypes in [0, 1]);
- ``global_orient``: (B, 3) axis-angle (radians) of the whole body about the pelvis;
- ``body_pose``: (B, J, 3) axis-angle (radians) per posable joint, about axes aligned with
  the body frame when the parent chain is at rest (so ``[a, 0, 0]`` is a rotation about
  the joint's left-right axis);
- ``transl``: (B, 3) metres, added after rotation.

``pack`` / ``unpack`` turn these into one (B, D) vector for optimisers, in the order above,
and :meth:`BodyModel.bounds` gives the box each entry lives in.

A backend (anny here; an SMPL-X backend would wrap ``smplx`` with user-supplied model
files) subclasses :class:`BodyModel` and implements :meth:`BodyModel._forward` plus the
attributes listed in its docstring; the rest (packing, bounds checks, keypoints, parts,
linear blend skinning) is shared.
"""

from __future__ import annotations

import dataclasses
from abc import ABC, abstractmethod

import torch

from icon.body.keypoints import keypoint_names
from icon.body.parts import PART_NAMES


@dataclasses.dataclass
class BodyParams:
    """Body parameters, batched. See the module docstring for frames and units."""

    shape: torch.Tensor  # (B, S)
    global_orient: torch.Tensor  # (B, 3) axis-angle, radians
    body_pose: torch.Tensor  # (B, J, 3) axis-angle, radians
    transl: torch.Tensor  # (B, 3) metres

    @property
    def batch_size(self) -> int:
        return self.shape.shape[0]

    def detach(self) -> BodyParams:
        return BodyParams(*(t.detach() for t in dataclasses.astuple(self)))

    def clone(self) -> BodyParams:
        return BodyParams(*(t.clone() for t in dataclasses.astuple(self)))

    def to(self, *args, **kwargs) -> BodyParams:
        return BodyParams(*(t.to(*args, **kwargs) for t in dataclasses.astuple(self)))

    def as_numpy(self) -> dict[str, object]:
        """Plain arrays keyed by field name, for ``np.savez`` / JSON."""
        return {f.name: getattr(self, f.name).detach().cpu().numpy()
                for f in dataclasses.fields(self)}

    @classmethod
    def from_numpy(cls, arrays, dtype=torch.float32, device=None) -> BodyParams:
        """Inverse of :meth:`as_numpy` (accepts any mapping of array-likes)."""
        return cls(*(torch.as_tensor(arrays[f.name], dtype=dtype, device=device)
                     for f in dataclasses.fields(cls)))


@dataclasses.dataclass
class BodyOutput:
    """What a body model returns for a batch of parameters."""

    vertices: torch.Tensor  # (B, V, 3) posed vertices, body frame, metres
    rest_vertices: torch.Tensor  # (B, V, 3) shaped vertices in the rest pose
    joints: torch.Tensor  # (B, J_all, 3) posed joint (bone head) positions, metres
    joint_transforms: torch.Tensor  # (B, J_all, 4, 4) skinning transforms rest -> posed


def lbs(rest_vertices: torch.Tensor, weights: torch.Tensor,
        transforms: torch.Tensor) -> torch.Tensor:
    """Linear blend skinning.

    Args:
        rest_vertices: (B, V, 3) vertices in the rest pose.
        weights: (V, J) dense skinning weights, rows sum to 1.
        transforms: (B, J, 4, 4) per-joint rigid transforms from rest to posed.

    Returns:
        (B, V, 3) posed vertices: ``sum_j w_vj * T_j @ [v, 1]``.
    """
    blended = torch.einsum("vj,bjrc->bvrc", weights, transforms[:, :, :3, :])  # (B, V, 3, 4)
    return (blended[..., :3] @ rest_vertices[..., None]).squeeze(-1) + blended[..., 3]


class BodyModel(torch.nn.Module, ABC):
    """A parametric body. Subclasses set, in ``__init__``:

    - ``name``: backend name;
    - ``faces``: (F, 3) int64 buffer, triangles, counter-clockwise seen from outside;
    - ``joint_names``: names of the posable joints, in ``body_pose`` order;
    - ``all_joint_names``: names of every joint (bone) the model has;
    - ``skinning_weights``: (V, J_all) dense buffer;
    - ``shape_names``: names of the shape coefficients;
    - buffers ``shape_lower/upper`` (S,), ``pose_lower/upper`` (J, 3),
      ``default_shape`` (S,);
    - optionally a buffer ``population_shape`` (S,): the mean shape of the people the
      project synthesises (the body fit's ``shape_prior_mean: population``);
    - ``_keypoint_regressors``: dict set name -> (K, V) buffer name;
    - ``bone_part``: (J_all,) int64 part index per joint.
    """

    name: str
    joint_names: tuple[str, ...]
    all_joint_names: tuple[str, ...]
    shape_names: tuple[str, ...]
    #: bound on |translation| per axis, metres (a person within 50 m of the origin)
    TRANSL_BOUND = 50.0

    # ---- what a backend implements -------------------------------------------------
    @abstractmethod
    def _forward(self, params: BodyParams) -> BodyOutput:
        """Evaluate the model (inputs already checked)."""

    # ---- shared API ------------------------------------------------------------------
    @property
    def num_vertices(self) -> int:
        return self.skinning_weights.shape[0]

    @property
    def num_shape(self) -> int:
        return len(self.shape_names)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    @property
    def dtype(self) -> torch.dtype:
        return self.skinning_weights.dtype

    @property
    def device(self) -> torch.device:
        return self.skinning_weights.device

    def forward(self, params: BodyParams) -> BodyOutput:
        """Posed body for ``params``; shapes are checked here."""
        self._check(params)
        return self._forward(params)

    def _check(self, p: BodyParams) -> None:
        b = p.shape.shape[0]
        expected = {"shape": (b, self.num_shape), "global_orient": (b, 3),
                    "body_pose": (b, self.num_joints, 3), "transl": (b, 3)}
        for field, shape in expected.items():
            got = tuple(getattr(p, field).shape)
            if got != shape:
                raise ValueError(f"{self.name} body: BodyParams.{field} has shape {got}, "
                                 f"expected {shape}")

    def default_params(self, batch_size: int = 1) -> BodyParams:
        """Average shape, rest pose (the backend's own), no translation."""
        kw = {"dtype": self.dtype, "device": self.device}
        return BodyParams(
            shape=self.default_shape.expand(batch_size, -1).clone(),
            global_orient=torch.zeros(batch_size, 3, **kw),
            body_pose=torch.zeros(batch_size, self.num_joints, 3, **kw),
            transl=torch.zeros(batch_size, 3, **kw),
        )

    def canonical_params(self, batch_size: int = 1) -> BodyParams:
        """The canonical pose used for canonicalisation (avatars). Backends may override."""
        return self.default_params(batch_size)

    # packing -------------------------------------------------------------------------
    def param_slices(self) -> dict[str, slice]:
        """Where each field lives in the packed vector."""
        sizes = {"shape": self.num_shape, "global_orient": 3,
                 "body_pose": 3 * self.num_joints, "transl": 3}
        out, start = {}, 0
        for name, size in sizes.items():
            out[name] = slice(start, start + size)
            start += size
        return out

    @property
    def num_params(self) -> int:
        return self.param_slices()["transl"].stop

    def pack(self, params: BodyParams) -> torch.Tensor:
        """(B, D) vector: shape, global_orient, body_pose (flattened), transl."""
        self._check(params)
        b = params.batch_size
        return torch.cat([params.shape, params.global_orient,
                          params.body_pose.reshape(b, -1), params.transl], dim=1)

    def unpack(self, x: torch.Tensor) -> BodyParams:
        """Inverse of :meth:`pack`; x: (B, D)."""
        if x.ndim != 2 or x.shape[1] != self.num_params:
            raise ValueError(f"packed {self.name} parameters must be (B, {self.num_params}), "
                             f"got {tuple(x.shape)}")
        s = self.param_slices()
        return BodyParams(shape=x[:, s["shape"]], global_orient=x[:, s["global_orient"]],
                          body_pose=x[:, s["body_pose"]].reshape(-1, self.num_joints, 3),
                          transl=x[:, s["transl"]])

    def bounds(self) -> tuple[torch.Tensor, torch.Tensor]:
        """(D,) lower and upper bounds of the packed vector.

        Shape: the backend's coefficient range. Pose: a coarse range-of-motion box per
        joint and axis (radians) that excludes anatomically impossible values; finer
        priors belong to the fitting code. Global orientation: [-pi, pi] per axis.
        Translation: +-:attr:`TRANSL_BOUND` metres.
        """
        kw = {"dtype": self.dtype, "device": self.device}
        pi = torch.full((3,), torch.pi, **kw)
        t = torch.full((3,), self.TRANSL_BOUND, **kw)
        lower = torch.cat([self.shape_lower, -pi, self.pose_lower.reshape(-1), -t])
        upper = torch.cat([self.shape_upper, pi, self.pose_upper.reshape(-1), t])
        return lower, upper

    def clamp(self, params: BodyParams) -> BodyParams:
        """Project parameters into their bounds (for projected optimisation)."""
        lower, upper = self.bounds()
        return self.unpack(torch.maximum(torch.minimum(self.pack(params), upper), lower))

    # keypoints -----------------------------------------------------------------------
    def keypoint_regressor(self, set_name: str) -> torch.Tensor:
        """(K, V) weights such that ``keypoints = W @ vertices``."""
        keypoint_names(set_name)  # clear error for an unknown set
        return getattr(self, self._keypoint_regressors[set_name])

    def keypoints(self, out: BodyOutput, set_name: str = "coco17") -> torch.Tensor:
        """(B, K, 3) keypoints of ``set_name`` on the posed body, metres, body frame."""
        return torch.einsum("kv,bvc->bkc", self.keypoint_regressor(set_name), out.vertices)

    def posed_keypoints(self, params: BodyParams, set_name: str = "coco17") -> torch.Tensor:
        """(B, K, 3) ``keypoints(self(params), set_name)``, differentiably, for callers that
        need the keypoints alone (a backend may get them without posing every vertex)."""
        return self.keypoints(self(params), set_name)

    def posed_points(self, params: BodyParams, set_name: str, vertex_index: torch.Tensor
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, K, 3) keypoints of ``set_name`` and (B, S, 3) the vertices ``vertex_index``
        (S,) of the posed body, differentiably: ``keypoints(out, set_name),
        out.vertices[:, vertex_index]`` with ``out = self(params)`` (a backend may pose
        only those vertices)."""
        out = self(params)
        return self.keypoints(out, set_name), out.vertices[:, vertex_index]

    def coarse_mesh(self) -> tuple[torch.Tensor, torch.Tensor]:
        """A coarser closed mesh on a subset of the body's vertices, for silhouettes:
        (S,) int64 vertex indices and (F', 3) int64 faces indexing that subset
        (counter-clockwise seen from outside). Here the body's own mesh; backends with a
        fine mesh override it."""
        return torch.arange(self.num_vertices, device=self.faces.device), self.faces

    # parts ---------------------------------------------------------------------------
    @property
    def part_names(self) -> tuple[str, ...]:
        return PART_NAMES

    @property
    def part_labels(self) -> torch.Tensor:
        """(V,) int64 part index per vertex (see :mod:`icon.body.parts`)."""
        return self._part_labels

    def skin(self, rest_vertices: torch.Tensor, out: BodyOutput,
             weights: torch.Tensor | None = None) -> torch.Tensor:
        """Skin arbitrary rest-pose points with the posed joints of ``out``.

        Args:
            rest_vertices: (B, N, 3) points in the rest pose (e.g. a garment).
            weights: (N, J_all) skinning weights for them; default the model's own
                (only when N == V).
        """
        w = self.skinning_weights if weights is None else weights
        return lbs(rest_vertices, w, out.joint_transforms)
