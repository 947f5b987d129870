"""Rigid-body kinematics of a skeleton, written for small batches on the CPU.

The body fit evaluates the kinematics of anny's 104 bones at every Adam step, and on two
cores the cost is the number of tensor operations, not their size. Two pieces do the same
mathematics as anny's own kinematics in fewer operations:

- :func:`special_procrustes`: the rotation nearest a 3x3 matrix (the rest bone frames
  are the rotations nearest blended cross-covariance matrices), by one batched SVD with
  a closed-form backward pass.
- :func:`forward_kinematics`: the posed bone frames from local deltas in anny's
  ``local-ref`` parameterisation. The chain product ``W_c = W_parent K_c`` is computed by
  ancestor doubling (:func:`ancestor_jumps`): ``ceil(log2(depth))`` batched products over
  all bones instead of one product per depth level (anny's 104 bones are 17 deep: 5
  products instead of 16).

Both agree with anny's (its ``roma`` Procrustes and level-by-level chain) to float
rounding, values and gradients, which the tests check in float64.
"""

from __future__ import annotations

import math

import torch


class _SpecialProcrustes(torch.autograd.Function):
    @staticmethod
    def forward(ctx, m):
        u, s, vh = torch.linalg.svd(m)
        # the sign of det(U V^T), folded into U's last column and the last singular value
        sign = torch.sign(torch.linalg.det(u) * torch.linalg.det(vh))
        sign = torch.where(sign == 0, torch.ones_like(sign), sign)
        flip = torch.ones_like(s)
        flip[..., -1] = sign
        u = u * flip[..., None, :]
        s = s * flip
        ctx.save_for_backward(u, s, vh)
        return u @ vh

    @staticmethod
    @torch.autograd.function.once_differentiable
    def backward(ctx, grad):
        u, s, vh = ctx.saved_tensors
        x = u.transpose(-1, -2) @ grad @ vh.transpose(-1, -2)
        denom = s[..., :, None] + s[..., None, :]
        y = (x - x.transpose(-1, -2)) / torch.where(denom == 0, torch.ones_like(denom), denom)
        return u @ y @ vh


def special_procrustes(m: torch.Tensor) -> torch.Tensor:
    """(..., 3, 3) -> (..., 3, 3): the rotation ``R`` (det +1) nearest ``m`` in the
    Frobenius norm, ``U diag(1, 1, det(U V^T)) V^T`` for ``m = U S V^T``.

    Differentiable: with the sign folded into ``U`` and the singular values ``s`` (so that
    ``R = U V^T``), ``dL/dm = U Y V^T`` with ``Y_ij = (X_ij - X_ji) / (s_i + s_j)`` and
    ``X = U^T (dL/dR) V``, the derivative of the polar factor. It is undefined where two
    signed singular values sum to zero (``m`` of rank below 2, or a reflection whose two
    smallest singular values are equal); those entries get no gradient.
    """
    return _SpecialProcrustes.apply(m)


def ancestor_jumps(parents: torch.Tensor) -> list[torch.Tensor]:
    """The index arrays of :func:`chain_product` for a tree.

    ``parents`` (J,) int64: each bone's parent, the root's (index 0) being 0. Returns
    ``ceil(log2(depth))`` arrays of J + 1 indices: ``jumps[k][c]`` is the ancestor
    ``2^k`` generations above bone ``c``, or J (an identity appended after the bones)
    past the root.
    """
    parents = torch.as_tensor(parents, dtype=torch.long)
    count = len(parents)
    up = torch.cat([parents, torch.tensor([count])])
    up[0] = count
    depth, node = 1, up.clone()  # the longest path to the root, in bones
    while not bool((node[:count] == count).all()):
        node, depth = up[node], depth + 1
    jumps = []
    for _ in range(math.ceil(math.log2(depth)) if depth > 1 else 0):
        jumps.append(up)
        up = up[up]
    return jumps


def chain_product(local: torch.Tensor, jumps: list[torch.Tensor]) -> torch.Tensor:
    """(B, J, 4, 4) local transforms ``K`` -> (B, J, 4, 4) ``X_c = X_parent(c) K_c``
    (the root's ``X_0 = K_0``), by ancestor doubling over :func:`ancestor_jumps`: after
    round ``k`` each entry holds the product of the ``2^(k+1)`` transforms nearest it on
    its path to the root."""
    b = local.shape[0]
    eye = torch.eye(4, dtype=local.dtype, device=local.device).expand(b, 1, 4, 4)
    x = torch.cat([local, eye], 1)
    for up in jumps:
        x = x[:, up.to(local.device)] @ x
    return x[:, :-1]


def forward_kinematics(rest_rotations: torch.Tensor, heads: torch.Tensor,
                       reference: torch.Tensor, parents: torch.Tensor,
                       jumps: list[torch.Tensor], rotations: torch.Tensor,
                       root_translation: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Posed bone frames from local rotations, anny's ``local-ref`` parameterisation.

    Args:
        rest_rotations: (B, J, 3, 3) each bone's rest orientation ``R_c``.
        heads: (B, J, 3) each bone's rest head ``h_c``, metres.
        reference: (J, 3, 3) each bone's reference orientation ``U_c``.
        parents: (J,) int64, the root's (index 0) being 0; ``jumps`` from
            :func:`ancestor_jumps` of it.
        rotations: (B, J, 3, 3) each bone's delta rotation ``D_c`` in world-aligned axes
            (identity for a bone at rest).
        root_translation: (B, 3) the root's translation, metres.

    Returns:
        transforms (B, J, 4, 4), each bone's rest-to-posed transform ``T_c = W_c P_c^-1``
        (``P_c = [R_c | h_c]``, what linear blend skinning applies), and poses (B, J, 4,
        4), the posed frames ``W_c``: ``W_c = W_p K_c`` with ``K_c = [U_p^T D_c U_c |
        U_p^T (A_p (h_c - h_p))]``, ``A_p = U_p R_p^T`` (the identity for the root's
        children), and the root's ``W_0 = [U_0^T D_0 U_0 | U_0^T d_0]``.
    """
    b, count = rotations.shape[:2]
    eye = torch.eye(3, dtype=rest_rotations.dtype, device=rest_rotations.device)
    ref = reference.to(rest_rotations)
    ref_parent_t = ref[parents].transpose(-1, -2)
    turn = torch.cat([eye.expand(b, 1, 3, 3),
                      ref[None, 1:] @ rest_rotations[:, 1:].transpose(-1, -2)], 1)
    offset = (turn[:, parents] @ (heads - heads[:, parents])[..., None])[..., 0]
    offset = torch.cat([root_translation[:, None], offset[:, 1:]], 1)
    local = torch.cat([torch.cat([ref_parent_t @ rotations @ ref,
                                  ref_parent_t @ offset[..., None]], -1),
                       _bottom_row(rest_rotations).expand(b, count, 1, 4)], -2)
    poses = chain_product(local, jumps)
    turn = poses[..., :3, :3] @ rest_rotations.transpose(-1, -2)
    shift = poses[..., :3, 3] - (turn @ heads[..., None])[..., 0]
    transforms = torch.cat([torch.cat([turn, shift[..., None]], -1), poses[..., 3:, :]], -2)
    return transforms, poses


def _bottom_row(like: torch.Tensor) -> torch.Tensor:
    return torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=like.dtype, device=like.device)
