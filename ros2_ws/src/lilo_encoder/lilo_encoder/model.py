"""The scene encoder: LSTMs over the ego and agent histories, MLP + max-pool over each map polyline, a
Transformer encoder over all tokens (padding masked), pooled into one embedding z; a classification head,
one learned prototype per class, and a small head for the optional scene-statistics loss.

Inputs are the perception tensors (:data:`lilo_perception.scene_tensors.ARRAY_KEYS`) batched on a leading
axis. Headings enter as (cos, sin) so that the wrap at +-pi is no discontinuity; positions, speeds and sizes
are divided by fixed scales so that every input is of order one.
"""

from __future__ import annotations

import torch
from torch import nn

from lilo_encoder.config import ModelConfig
from lilo_encoder.scene_statistics import STATISTICS

POS_SCALE = 40.0  # m
SPEED_SCALE = 10.0  # m/s
ACCEL_SCALE = 3.0  # m/s^2
SIZE_SCALE = 5.0  # m

#: Token kinds (their order in the token sequence): ego, agents, lanes, crosswalks, route lanes.
TOKEN_KINDS = ('ego', 'agent', 'lane', 'crosswalk', 'route_lane')


def _with_angle(x: torch.Tensor, heading_channel: int = 2) -> torch.Tensor:
    """Positions scaled, heading replaced by (cos, sin); the remaining channels kept."""
    h = x[..., heading_channel]
    return torch.cat(
        [x[..., :2] / POS_SCALE, torch.cos(h)[..., None], torch.sin(h)[..., None], x[..., heading_channel + 1 :]],
        dim=-1,
    )


def _agent_inputs(agents: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    # x, y, heading, vx, vy, yaw_rate, length, width, 3 x type  ->  12 channels + valid flag
    a = torch.cat(
        [
            agents[..., :2] / POS_SCALE,
            torch.cos(agents[..., 2:3]),
            torch.sin(agents[..., 2:3]),
            agents[..., 3:5] / SPEED_SCALE,
            agents[..., 5:6],
            agents[..., 6:8] / SIZE_SCALE,
            agents[..., 8:11],
        ],
        dim=-1,
    )
    return torch.cat([a * mask[..., None], mask[..., None].float()], dim=-1)


def _ego_inputs(ego: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    # x, y, heading, vx, vy, ax, ay, yaw_rate -> 9 channels + valid flag
    e = torch.cat(
        [
            ego[..., :2] / POS_SCALE,
            torch.cos(ego[..., 2:3]),
            torch.sin(ego[..., 2:3]),
            ego[..., 3:5] / SPEED_SCALE,
            ego[..., 5:7] / ACCEL_SCALE,
            ego[..., 7:8],
        ],
        dim=-1,
    )
    return torch.cat([e * mask[..., None], mask[..., None].float()], dim=-1)


class PolylineEncoder(nn.Module):
    """Per-point MLP, then a max-pool over the valid points of each polyline (PointNet/VectorNet style).

    Only polylines with at least one valid point go through the MLP (most rows are padding); the others
    get a zero token, which the Transformer's padding mask then ignores.
    """

    def __init__(self, in_dim: int, hidden: int, out_dim: int):
        super().__init__()
        self.hidden = hidden
        self.point = nn.Sequential(nn.Linear(in_dim, hidden), nn.ReLU(), nn.Linear(hidden, hidden), nn.ReLU())
        self.out = nn.Linear(hidden, out_dim)

    def forward(self, points: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        lead = mask.shape[:-1]
        valid = mask.any(dim=-1)
        rows = valid.reshape(-1).nonzero().squeeze(1)
        pts = points.reshape(-1, *points.shape[-2:]).index_select(0, rows)
        m = mask.reshape(-1, mask.shape[-1]).index_select(0, rows)
        h = self.point(pts).masked_fill(~m[..., None], float('-inf')).amax(dim=1)  # (V, hidden)
        full = h.new_zeros(valid.numel(), self.hidden).index_copy(0, rows, h)
        return self.out(full).reshape(*lead, -1), valid


class HistoryEncoder(nn.Module):
    """An LSTM over each history with any valid step; the last hidden state is the token."""

    def __init__(self, in_dim: int, hidden: int, out_dim: int):
        super().__init__()
        self.hidden = hidden
        self.lstm = nn.LSTM(in_dim, hidden, batch_first=True)
        self.out = nn.Linear(hidden, out_dim)

    def forward(self, seq: torch.Tensor, mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        lead = mask.shape[:-1]
        valid = mask.any(dim=-1)
        rows = valid.reshape(-1).nonzero().squeeze(1)
        x = seq.reshape(-1, *seq.shape[-2:]).index_select(0, rows)
        _, (h, _) = self.lstm(x)
        full = h[-1].new_zeros(valid.numel(), self.hidden).index_copy(0, rows, h[-1])
        return self.out(full).reshape(*lead, -1), valid


class SceneEncoder(nn.Module):
    def __init__(self, cfg: ModelConfig, num_classes: int):
        super().__init__()
        d = cfg.d_model
        self.cfg = cfg
        self.num_classes = num_classes
        self.ego = HistoryEncoder(10, cfg.lstm_hidden, d)
        self.agents = HistoryEncoder(13, cfg.lstm_hidden, d)
        self.lanes = PolylineEncoder(8, cfg.polyline_hidden, d)  # x, y, cos, sin, 4 x light
        self.crosswalks = PolylineEncoder(4, cfg.polyline_hidden, d)
        self.route = PolylineEncoder(4, cfg.polyline_hidden, d)
        self.kind = nn.Embedding(len(TOKEN_KINDS), d)
        nn.init.normal_(self.kind.weight, std=0.02)  # unit-variance default would drown the token content
        layer = nn.TransformerEncoderLayer(d, cfg.num_heads, cfg.ff_dim, cfg.dropout, batch_first=True, norm_first=True)
        self.transformer = nn.TransformerEncoder(layer, cfg.num_layers, enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.pool = nn.Sequential(nn.Linear(2 * d, d), nn.ReLU(), nn.Linear(d, cfg.embed_dim))
        self.classifier = nn.Linear(cfg.embed_dim, num_classes)
        self.prototypes = nn.Parameter(torch.randn(num_classes, cfg.embed_dim) / cfg.embed_dim**0.5)
        # reads label-free scene statistics back from the normalised z (trained only when aux_weight > 0)
        self.aux_head = nn.Linear(cfg.embed_dim, len(STATISTICS))

    def embed(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """The (unnormalised) scene embedding z, (B, embed_dim)."""
        ego_mask = batch['ego_mask'][:, None]
        ego, _ = self.ego(_ego_inputs(batch['ego'], batch['ego_mask'])[:, None], ego_mask)  # (B, 1, d)
        agents, agent_valid = self.agents(
            _agent_inputs(batch['agents'], batch['agents_mask']), batch['agents_mask']
        )  # (B, N, d)
        lanes, lane_valid = self.lanes(_with_angle(batch['lanes']), batch['lanes_mask'])
        cws, cw_valid = self.crosswalks(_with_angle(batch['crosswalks']), batch['crosswalks_mask'])
        route, route_valid = self.route(_with_angle(batch['route_lanes']), batch['route_lanes_mask'])
        groups = (ego, agents, lanes, cws, route)
        tokens = torch.cat([g + self.kind.weight[k] for k, g in enumerate(groups)], dim=1)
        # the ego token is always attended to (it is the query the pooled embedding starts from)
        always = torch.ones(ego.shape[:2], dtype=torch.bool)
        valid = torch.cat([always, agent_valid, lane_valid, cw_valid, route_valid], dim=1)
        out = self.norm(self.transformer(tokens, src_key_padding_mask=~valid))
        pooled = out.masked_fill(~valid[..., None], float('-inf')).amax(dim=1)
        return self.pool(torch.cat([out[:, 0], pooled], dim=-1))

    def forward(self, batch: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        """(z, class logits)."""
        z = self.embed(batch)
        return z, self.classifier(z)
