"""Warm PDM-Closed's compiled kernels before the first planned tick.

The numba kernels (proposal unroll, collision and area checks, the LQR tracker and bicycle model) compile on
their first call: 5.9 s with a cold cache, 0.28 s from numba's on-disk cache. A planner node that paid this
on the simulator's first tick would miss its deadline and the simulator would brake. :func:`warm_up` plans
once, with a throwaway planner, for a synthetic ego driving along the start of the route, so the node's own
planner (and its state) is untouched and every kernel is compiled or loaded from the cache.
"""

from __future__ import annotations

import time

import numpy as np

from lilo_common.maps.map_api import MapAPI
from lilo_common.planning import HISTORY_BUFFER_SIZE, PlannerInitialization, PlannerInput
from lilo_common.state import EgoState, TrackedObjects
from lilo_planner.behavior import BehaviorParameters
from lilo_planner.pdm.planner import PDMClosedPlanner, PDMOptions

WARMUP_SPEED_MPS = 5.0
DT_US = 100_000


def synthetic_input(map_api: MapAPI, roadblock_ids: list[str]) -> PlannerInput:
    """A 2 s history of an ego at constant speed on the first lane of the route's first roadblock."""
    block = map_api.roadblock_like(roadblock_ids[0])
    lane = map_api.edge(block.edge_ids[0])
    x, y = (float(v) for v in lane.baseline.xy[0])
    heading = float(lane.baseline.heading[0])
    vx = WARMUP_SPEED_MPS
    history = []
    for k in range(HISTORY_BUFFER_SIZE):
        back = (HISTORY_BUFFER_SIZE - 1 - k) * DT_US * 1e-6 * vx
        history.append(EgoState(k * DT_US, x - back * np.cos(heading), y - back * np.sin(heading), heading, vx=vx))
    return PlannerInput(
        iteration=0,
        time_us=history[-1].time_us,
        ego_history=history,
        observation_history=[TrackedObjects() for _ in history],
        traffic_lights={},
    )


def warm_up(
    behavior: BehaviorParameters, options: PDMOptions, map_api: MapAPI, roadblock_ids: list[str], mission_goal=None
) -> float:
    """Plan once with a throwaway planner; the seconds it took (compilation included)."""
    start = time.perf_counter()
    planner = PDMClosedPlanner(behavior, options)
    planner.initialize(PlannerInitialization(list(roadblock_ids), mission_goal, map_api))
    planner.compute_trajectory(synthetic_input(map_api, list(roadblock_ids)))
    return time.perf_counter() - start
