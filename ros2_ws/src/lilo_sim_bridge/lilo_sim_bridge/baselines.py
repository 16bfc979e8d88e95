"""The log-replay baseline (nuPlan's LogFuturePlanner, "the expert"): it returns the logged ego future.

Like the devkit's planner (log_future_planner.yaml: 8 s future) the trajectory covers exactly 8 s; it
keeps the log's 0.1 s states instead of the devkit's 16 poses at 0.5 s. The ego is still driven through
the controller, so the expert scores slightly below a perfect replay, as in nuPlan. Near the end of a
scenario the log holds less than 8 s of future; the trajectory is then extended at the last logged speed
and heading so that it always covers the required horizon (nuPlan's planner returns the shorter future).
"""

from __future__ import annotations

import numpy as np

from lilo_common.planning import (
    MIN_TRAJECTORY_HORIZON_S,
    AbstractPlanner,
    PlannerInitialization,
    PlannerInput,
    Trajectory,
)
from lilo_common.scenario import INTERVAL_US, Scenario
from lilo_common.state import StateIndex as S


class LogReplayPlanner(AbstractPlanner):
    name = 'log_replay'

    def __init__(self, scenario: Scenario, horizon_s: float = MIN_TRAJECTORY_HORIZON_S):
        self.scenario = scenario
        self.horizon_us = int(round(horizon_s * 1e6))
        ego = scenario.expert_trajectory
        self._times = np.array([s.time_us for s in ego], dtype=np.int64)
        self._states = np.stack([s.to_array() for s in ego])

    def initialize(self, initialization: PlannerInitialization) -> None:
        pass

    def compute_trajectory(self, planner_input: PlannerInput) -> Trajectory:
        start = int(np.searchsorted(self._times, planner_input.time_us))
        stop = int(np.searchsorted(self._times, planner_input.time_us + self.horizon_us, side='right'))
        times = self._times[start:stop]
        states = self._states[start:stop]
        missing = planner_input.time_us + self.horizon_us - int(times[-1])
        if missing > 0:
            k = np.arange(1, -(-missing // INTERVAL_US) + 1)
            last = states[-1]
            speed = np.hypot(last[S.VELOCITY_X], last[S.VELOCITY_Y])
            ext = np.repeat(last[None], len(k), axis=0)
            ext[:, S.X] += np.cos(last[S.HEADING]) * speed * k * INTERVAL_US * 1e-6
            ext[:, S.Y] += np.sin(last[S.HEADING]) * speed * k * INTERVAL_US * 1e-6
            ext[:, S.ACCELERATION_X :] = 0.0
            ext[:, S.VELOCITY_X], ext[:, S.VELOCITY_Y] = speed, 0.0
            times = np.concatenate([times, times[-1] + k * INTERVAL_US])
            states = np.concatenate([states, ext])
        return Trajectory(times.astype(np.int64), states)
