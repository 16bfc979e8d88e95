"""Perception configuration: tensor shapes, query radius and motion-description thresholds.

A :class:`lilo_common.config.Config`: the defaults (the paper's shapes) are the fields' defaults, bounds and
finiteness live in the field metadata, and :func:`load_config` reads a YAML override (unknown keys, NaN,
infinity and out-of-range values refused with a :class:`ConfigError` naming the file and the key).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

from lilo_common.config import Config, setting

#: Channels of each tensor's last axis (documented in docs/encoder.md).
LANE_CHANNELS = ('x', 'y', 'heading', 'tl_green', 'tl_yellow', 'tl_red', 'tl_unknown')
POLYLINE_CHANNELS = ('x', 'y', 'heading')
AGENT_CHANNELS = (
    'x',
    'y',
    'heading',
    'vx',
    'vy',
    'yaw_rate',
    'length',
    'width',
    'is_vehicle',
    'is_pedestrian',
    'is_bicycle',
)
EGO_CHANNELS = ('x', 'y', 'heading', 'vx', 'vy', 'ax', 'ay', 'yaw_rate')


@dataclass(frozen=True)
class PerceptionConfig(Config):
    """M_R 40x50x7, M_C 5x30x3, M_L 10x50x3, H NxTxk with N = 20 agents over T = 21 steps (2 s at 10 Hz + now)."""

    SOURCE: ClassVar[str] = 'perception config'

    radius_m: float = setting(80.0, low=0.0, high=1000.0, low_open=True, doc='map query radius around the ego [m]')
    max_lanes: int = setting(40, low=1, high=1000, doc='M_R rows: lanes and lane connectors, nearest first')
    lane_points: int = setting(50, low=2, high=1000, doc='waypoints per lane, along the part inside the radius')
    max_crosswalks: int = setting(5, low=1, high=1000, doc='M_C rows')
    crosswalk_points: int = setting(30, low=2, high=1000, doc='points along each crosswalk outline')
    max_route_lanes: int = setting(10, low=1, high=1000, doc='M_L rows: lanes and connectors of the route')
    route_lane_points: int = setting(50, low=2, high=1000, doc='waypoints per route lane')
    max_agents: int = setting(20, low=1, high=1000, doc='H rows: vehicles, pedestrians, bicycles, nearest first')
    history_steps: int = setting(21, low=1, high=1000, doc='H columns: past steps incl. the current one (0.1 s)')
    dense_spacing_m: float = setting(
        1.0, low=0.0, high=100.0, low_open=True, doc='spacing of the per-map centerline cache used for clipping [m]'
    )
    lead_lateral_m: float = setting(
        1.8, low=0.0, high=100.0, low_open=True, doc='an agent this close laterally to the ego path is in-lane [m]'
    )
    lead_range_m: float = setting(60.0, low=0.0, high=1000.0, low_open=True, doc='farthest lead agent mentioned [m]')
    nearby_range_m: float = setting(30.0, low=0.0, high=1000.0, low_open=True, doc='agents this close are listed [m]')
    max_nearby: int = setting(6, low=1, high=1000, doc='at most this many agents listed')
    crosswalk_near_m: float = setting(
        3.0, low=0.0, high=100.0, low_open=True, doc='a pedestrian this close to a crosswalk is at it [m]'
    )
    light_range_m: float = setting(
        60.0, low=0.0, high=1000.0, low_open=True, doc='traffic lights on the route this far ahead are mentioned [m]'
    )


def load_config(path: str | Path | None = None) -> PerceptionConfig:
    """A perception YAML override (the field defaults when ``path`` is None)."""
    return PerceptionConfig() if path is None else PerceptionConfig.from_yaml(path)
