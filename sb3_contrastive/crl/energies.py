"""Energy functions ``f(phi, psi)`` of the two-tower critic: the logits of the contrastive losses."""

import torch as th
import torch.nn.functional as F

from sb3_contrastive.common.precision import full_precision

ENERGIES = ("dot", "l2", "l2_squared", "cosine")


def _squared_distances(phi: th.Tensor, psi: th.Tensor, pairwise: bool) -> th.Tensor:
    if pairwise:  # |phi_i|^2 + |psi_j|^2 - 2 phi_i . psi_j, without a (n, B, B, d) difference tensor
        squared = phi.square().sum(-1, keepdim=True) + psi.square().sum(-1).unsqueeze(1) - 2 * th.bmm(phi, psi.transpose(1, 2))
        return squared.clamp_min(0.0)
    return (phi - psi).square().sum(-1)


def energy(
    phi: th.Tensor, psi: th.Tensor, kind: str = "dot", log_temperature: th.Tensor | None = None, pairwise: bool = True
) -> th.Tensor:
    """
    :param phi: ``(n_critics, B, d)`` state-action representations
    :param psi: ``(n_critics, B, d)`` goal representations
    :param kind: ``"dot"`` (the paper's inner product), ``"l2"`` (minus the L2 distance), ``"l2_squared"``
        (minus the squared L2 distance) or ``"cosine"`` (cosine similarity divided by a temperature)
    :param log_temperature: Log of the temperature of ``"cosine"`` (learnable)
    :param pairwise: If True, the ``(n_critics, B, B)`` matrix ``f(phi_i, psi_j)``; else the ``(n_critics, B)``
        values ``f(phi_i, psi_i)``
    :return: The logits, in float32 also under bfloat16 autocast (``sb3_contrastive.common.precision``)
    """
    with full_precision(phi):  # float32 arithmetic: no bfloat16 rounding of the logits
        phi, psi = phi.float(), psi.float()
        if kind == "dot":
            return th.bmm(phi, psi.transpose(1, 2)) if pairwise else (phi * psi).sum(-1)
        if kind == "l2_squared":
            return -_squared_distances(phi, psi, pairwise)
        if kind == "l2":
            # The floor keeps the gradient of the square root finite where phi = psi.
            return -_squared_distances(phi, psi, pairwise).clamp_min(1e-12).sqrt()
        if kind == "cosine":
            assert log_temperature is not None, "the cosine energy needs a temperature"
            return energy(F.normalize(phi, dim=-1), F.normalize(psi, dim=-1), "dot", pairwise=pairwise) / log_temperature.exp()
    raise ValueError(f"Unknown energy {kind!r}: choose one of {ENERGIES}.")
