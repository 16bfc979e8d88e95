"""Label-free scene statistics that the optional auxiliary loss asks the embedding to keep.

The paper's loss only rewards what separates the *trained* classes; a factor that no trained class needs
(pedestrians at a crosswalk, a dense column of neighbours, lateral ego motion, parked cars at the kerb)
can be squeezed out of z, and a type defined by it then lands on the nearest trained prototype. Asking a
small head to read these generic factors back from the normalised embedding keeps them in z without
using any label. Every statistic is computed from the perception tensors of the batch itself and scaled
to order one.
"""

from __future__ import annotations

import numpy as np
import torch

#: Names of the columns of :func:`scene_statistics` (documented in docs/encoder.md).
STATISTICS = (
    'ego_speed',
    'ego_accel',
    'ego_lat_accel',
    'ego_yaw_rate',
    'ego_lateral_shift',
    'vehicles_30m',
    'pedestrians_30m',
    'stopped_vehicles_30m',
    'pedestrian_crosswalk_gap',
    'lead_gap',
    'lead_speed_delta',
    'route_offset',
    'longest_vehicle',
    'crosswalks',
    'red_lanes',
)


@torch.no_grad()
def scene_statistics(batch: dict[str, torch.Tensor]) -> torch.Tensor:
    """(B, len(STATISTICS)) statistics of each scene, from the ego-frame perception tensors."""
    ego = batch['ego'][:, -1]
    speed = torch.hypot(ego[:, 3], ego[:, 4])
    now = batch['agents'][:, :, -1]  # (B, N, 11)
    valid = batch['agents_mask'][:, :, -1]
    dist = torch.hypot(now[..., 0], now[..., 1])
    near = valid & (dist <= 30.0)
    veh, ped = now[..., 8] > 0.5, now[..., 9] > 0.5
    a_speed = torch.hypot(now[..., 3], now[..., 4])

    def count(m: torch.Tensor) -> torch.Tensor:
        return torch.log1p(m.float().sum(dim=1))

    cw = batch['crosswalks'][..., :2].flatten(1, 2)  # (B, K*P, 2)
    cw_ok = batch['crosswalks_mask'].flatten(1, 2)
    gap = torch.cdist(now[..., :2], cw)  # (B, N, K*P)
    gap = gap.masked_fill(~(valid & ped)[..., None] | ~cw_ok[:, None, :], 20.0)
    ped_cw = gap.flatten(1).amin(dim=1).clamp(max=20.0) / 20.0

    ahead = valid & veh & (now[..., 0] > 0) & (now[..., 1].abs() < 2.0)
    lead_x = now[..., 0].masked_fill(~ahead, 60.0)
    lead_gap, lead_idx = lead_x.clamp(max=60.0).min(dim=1)
    lead_speed = a_speed.gather(1, lead_idx[:, None])[:, 0]
    has_lead = ahead.any(dim=1)
    lead_dv = torch.where(has_lead, lead_speed - speed, torch.zeros_like(speed))

    route = batch['route_lanes']
    close = batch['route_lanes_mask'] & (route[..., 0].abs() < 5.0)
    offset = route[..., 1].abs().masked_fill(~close, 10.0).flatten(1).amin(dim=1).clamp(max=10.0)

    length = (now[..., 6] * (near & veh)).amax(dim=1)
    lane_rows = batch['lanes_mask'].any(dim=-1)
    red = (batch['lanes'][:, :, 0, 5] > 0.5) & lane_rows
    return torch.stack(
        [
            speed / 10.0,
            ego[:, 5] / 3.0,
            ego[:, 6] / 3.0,
            ego[:, 7],
            batch['ego'][:, 0, 1] / 5.0,
            count(near & veh),
            count(near & ped),
            count(near & veh & (a_speed < 0.5)),
            ped_cw,
            lead_gap / 60.0,
            lead_dv / 10.0,
            offset / 5.0,
            length / 10.0,
            batch['crosswalks_mask'].any(dim=-1).float().sum(dim=1) / 5.0,
            red.float().sum(dim=1) / 10.0,
        ],
        dim=1,
    )


class StatisticsEmbedder:
    """The ``SceneEmbedder`` interface (``perception``, ``embed_batch``) over :func:`scene_statistics`,
    L2-normalised so that a memory's cosine distance applies unchanged: the "without scene encoder" ablation's
    key and the memory cross-validation's ``statistics`` retrieval features."""

    def __init__(self):
        from lilo_perception.config import load_config

        self.perception = load_config()

    def embed_batch(self, batch) -> tuple[np.ndarray, None]:
        s = scene_statistics(batch).numpy().astype(np.float32)
        norm = np.linalg.norm(s, axis=1, keepdims=True)
        return s / np.maximum(norm, 1e-9), None
