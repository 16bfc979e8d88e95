"""The training loss L = L_PRO + lambda * L_CLS.

With the cosine distance D_ij = 1 - cos(z_i, P_j) between embedding i and prototype j, and y_ij = 1 when
sample i is of class j:

    L_PRO = mean_i [ max(D_i,y_i - m_p, 0) + 1/(C-1) * sum_{j != y_i} max(m_n - D_ij, 0) ]

i.e. per sample, the pull towards its own prototype plus the *mean* push away from the C-1 others, then
the mean over the batch. Averaging the negative terms (rather than summing or averaging over all i, j
pairs) keeps the pull and the push of equal weight whatever the number of classes. L_CLS is the
cross-entropy of the classification head.

Optional (``aux_weight > 0``, off in the paper's loss): a mean-squared error that asks a linear head on
the normalised z to read back label-free scene statistics (:mod:`lilo_encoder.scene_statistics`), so
that factors no trained class needs stay in the embedding for types it has not seen.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from lilo_encoder.config import LossConfig


def prototype_distances(z: torch.Tensor, prototypes: torch.Tensor) -> torch.Tensor:
    """D (B, C) = 1 - cosine similarity of every embedding with every prototype."""
    return 1.0 - F.normalize(z, dim=-1) @ F.normalize(prototypes, dim=-1).T


def prototype_loss(
    z: torch.Tensor, prototypes: torch.Tensor, labels: torch.Tensor, margin_pos: float, margin_neg: float
) -> torch.Tensor:
    d = prototype_distances(z, prototypes)
    y = F.one_hot(labels, prototypes.shape[0]).to(d.dtype)
    pos = (y * torch.clamp(d - margin_pos, min=0.0)).sum(dim=1)
    neg = ((1.0 - y) * torch.clamp(margin_neg - d, min=0.0)).sum(dim=1) / max(prototypes.shape[0] - 1, 1)
    return (pos + neg).mean()


def total_loss(
    z: torch.Tensor,
    logits: torch.Tensor,
    prototypes: torch.Tensor,
    labels: torch.Tensor,
    cfg: LossConfig,
    aux: tuple[torch.Tensor, torch.Tensor] | None = None,
) -> tuple[torch.Tensor, dict[str, float]]:
    """L = L_PRO + lambda * L_CLS (+ aux_weight * MSE(aux prediction, scene statistics) when ``aux`` is given)."""
    l_pro = prototype_loss(z, prototypes, labels, cfg.margin_pos, cfg.margin_neg)
    l_cls = F.cross_entropy(logits, labels)
    loss = l_pro + cfg.lambda_cls * l_cls
    parts = {'l_pro': float(l_pro.detach()), 'l_cls': float(l_cls.detach())}
    if aux is not None:
        l_aux = F.mse_loss(*aux)
        loss = loss + cfg.aux_weight * l_aux
        parts['l_aux'] = float(l_aux.detach())
    parts['loss'] = float(loss.detach())
    return loss, parts
