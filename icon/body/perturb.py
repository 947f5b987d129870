"""Random perturbation of body parameters: the paper's noisy initial bodies, for anny.

ICON trains and evaluates its normal-guided refinement on bodies whose parameters were
disturbed by uniform noise: ``theta += 0.15 * mu`` (SMPL pose, axis-angle radians) and
``beta += 0.5 * mu`` (SMPL shape), ``mu ~ U[-1, 1]`` independently per entry. This module
is the anny counterpart; see :func:`perturb_params` for how the magnitudes translate.
"""

from __future__ import annotations

import numpy as np
import torch

from icon.body.model import BodyModel, BodyParams

#: the paper's pose noise amplitude (radians per axis-angle entry)
POSE_SCALE = 0.15
#: shape noise amplitude in anny phenotype units; see :func:`perturb_params`
SHAPE_SCALE = 0.125


def perturb_params(body: BodyModel, params: BodyParams, rng: np.random.Generator,
                   pose_scale: float = POSE_SCALE, shape_scale: float = SHAPE_SCALE,
                   scale: float = 1.0) -> BodyParams:
    """Add the paper's uniform noise to a body's pose and shape, then project into bounds.

    With ``mu ~ U[-1, 1]`` drawn independently for every entry:

    - ``global_orient`` and ``body_pose`` (axis-angle, radians): ``+= pose_scale * scale * mu``,
      the paper's ``theta += 0.15 * mu`` unchanged (both are axis-angle radians);
    - ``shape``: ``+= shape_scale * scale * mu``. The paper's ``beta += 0.5 * mu`` is half a
      standard deviation, because SMPL betas are PCA coefficients with unit variance.
      anny's 6 phenotypes instead live in [0, 1]. Reading that range as covering the
      population's +-2 standard deviations (SD = 0.25), half an SD is 0.125, the default;
    - ``transl`` unchanged (the refinement loop starts from a fitted camera).

    The result is projected into :meth:`BodyModel.bounds` (``body.clamp``), so a value
    near a bound moves less than the amplitude (the joint limits and the phenotype box).

    Args:
        body: the model, for its bounds.
        params: (B, ...) parameters to perturb (not modified).
        rng: the only source of randomness: the same generator state gives the same result.
            Draws, in order, shape (B, S), global_orient (B, 3), body_pose (B, J, 3).
        pose_scale: amplitude for pose and orientation entries, radians.
        shape_scale: amplitude for shape entries, phenotype units.
        scale: a common factor on both amplitudes (0 returns the parameters unchanged).

    Returns:
        New :class:`BodyParams`, same dtype and device as ``params``, detached.
    """
    p = params.detach()

    def noise(like: torch.Tensor, amplitude: float) -> torch.Tensor:
        mu = rng.uniform(-1.0, 1.0, size=tuple(like.shape))
        return torch.as_tensor(amplitude * mu, dtype=like.dtype, device=like.device)

    noisy = BodyParams(
        shape=p.shape + noise(p.shape, shape_scale * scale),
        global_orient=p.global_orient + noise(p.global_orient, pose_scale * scale),
        body_pose=p.body_pose + noise(p.body_pose, pose_scale * scale),
        transl=p.transl.clone(),
    )
    return body.clamp(noisy)
