"""Optional instance-contrastive term: keep every scene distinguishable from the other scenes of a batch.

The prototype loss only asks z to separate the trained classes, so a scene of a type the encoder never saw
is mapped onto the prototype of the nearest trained class (docs/encoder.md, "What limits them"). This term
(on when ``loss.contrastive_weight > 0``; off in the paper's loss) is NT-Xent (SimCLR) between the
embedding of each frame and the embedding of an augmented view of the same frame, the other frames of the
batch being the negatives. It needs no labels, so it keeps what makes a scene unlike its neighbours even
where no trained class needs it.

The augmented view drops a random share of the valid agent and map rows (whole rows: masks off, values
zeroed, exactly like padding) and runs with a fresh dropout draw; the ego history is never dropped.
Randomness comes from torch's global generator, which training seeds.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

#: Row-masked tensors of the augmented view: (array key, mask key).
DROPPABLE = (
    ('agents', 'agents_mask'),
    ('lanes', 'lanes_mask'),
    ('crosswalks', 'crosswalks_mask'),
    ('route_lanes', 'route_lanes_mask'),
)


def drop_rows(batch: dict[str, torch.Tensor], rate: float) -> dict[str, torch.Tensor]:
    """A copy of ``batch`` in which each agent / polyline row is dropped with probability ``rate``."""
    out = dict(batch)
    for key, mkey in DROPPABLE:
        mask = batch[mkey]
        keep = torch.rand(mask.shape[:2]) >= rate  # (B, rows)
        new_mask = mask & keep[:, :, None]
        out[mkey] = new_mask
        out[key] = batch[key] * new_mask[..., None].to(batch[key].dtype)
    return out


def nt_xent(z1: torch.Tensor, z2: torch.Tensor, temperature: float) -> torch.Tensor:
    """SimCLR's normalised-temperature cross-entropy over 2B views; positives are (i, i + B)."""
    n = z1.shape[0]
    z = F.normalize(torch.cat([z1, z2]), dim=-1)
    sim = (z @ z.T) / temperature
    sim = sim.masked_fill(torch.eye(2 * n, dtype=torch.bool), float('-inf'))
    target = torch.cat([torch.arange(n, 2 * n), torch.arange(0, n)])
    return F.cross_entropy(sim, target)
