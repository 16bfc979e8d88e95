"""nuPlan's non-reactive closed loop: 10 Hz, agents and traffic lights replayed from the log, the ego driven
by the planner's trajectory through the two-stage controller (LQR tracker + kinematic bicycle).

One run = ``initialize`` once, then for iterations 0 .. N−2: build the PlannerInput (the 22-sample buffer,
the lights of this iteration), get and validate the trajectory, record the sample, and advance the ego one
0.1 s tick with :func:`lilo_common.control.simulate_tracking` on the trajectory resampled every 0.1 s from
the current time. The observation of the next iteration is the logged one (non-reactive agents).
"""

from __future__ import annotations

import time

import numpy as np

from lilo_common.control import simulate_tracking
from lilo_common.errors import LiloError
from lilo_common.geometry import normalize_angle, unwrap_angles
from lilo_common.planning import (
    MIN_TRAJECTORY_HORIZON_S,
    AbstractPlanner,
    InvalidTrajectory,
    PlannerInitialization,
    PlannerInput,
    Trajectory,
)
from lilo_common.scenario import INTERVAL_S, Scenario
from lilo_common.state import EgoState
from lilo_sim_bridge.history import HistoryBuffer, SimulationHistory


class SimulationFailure(LiloError):
    """The planner failed the scenario (raised, or returned an invalid trajectory); names the iteration."""


def reference_poses(trajectory: Trajectory, now_us: int, dt_s: float = INTERVAL_S) -> np.ndarray:
    """(T, 3) trajectory poses at now, now + dt, ... up to its end (heading unwrapped, then wrapped back)."""
    end = int(trajectory.time_us[-1])
    t = now_us + np.arange(int((end - now_us) // int(dt_s * 1e6)) + 1) * int(dt_s * 1e6)
    tt = trajectory.time_us.astype(float)
    s = trajectory.states
    heading = unwrap_angles(s[:, 2])
    return np.stack(
        [np.interp(t, tt, s[:, 0]), np.interp(t, tt, s[:, 1]), normalize_angle(np.interp(t, tt, heading))], -1
    )


def check_trajectory(trajectory, now_us: int, min_horizon_s: float = MIN_TRAJECTORY_HORIZON_S) -> None:
    """Raise InvalidTrajectory unless the planner's output is a valid trajectory covering the horizon."""
    if not isinstance(trajectory, Trajectory):
        raise InvalidTrajectory(f'planner returned {type(trajectory).__name__}, not a Trajectory')
    trajectory.validate(min_horizon_s)
    ahead = (int(trajectory.time_us[-1]) - now_us) * 1e-6
    if ahead < min_horizon_s - 1e-6:
        raise InvalidTrajectory(
            f'trajectory ends {ahead:.2f} s after the current time, at least {min_horizon_s:.1f} s is required'
        )
    if int(trajectory.time_us[0]) > now_us + int(INTERVAL_S * 1e6) // 2:
        raise InvalidTrajectory('trajectory starts after the current time')


def stop_trajectory(
    ego: EgoState, min_horizon_s: float = MIN_TRAJECTORY_HORIZON_S, dt_s: float = INTERVAL_S
) -> Trajectory:
    """The fallback when no valid trajectory came: hold the current pose at zero speed, so the tracker
    brakes the ego to a stop where it is."""
    steps = int(round(min_horizon_s / dt_s))
    states = np.zeros((steps + 1, 11))
    states[:, :3] = (ego.x, ego.y, ego.heading)
    return Trajectory(ego.time_us + np.arange(steps + 1, dtype=np.int64) * int(dt_s * 1e6), states)


class ClosedLoop:
    """One scenario's closed loop, one tick at a time: :func:`run_simulation` and the sim_bridge node both
    drive it, so the graph and the direct run share every line of the loop.

    Per tick: :meth:`planner_input` (the 22-sample buffer, this iteration's lights), the caller gets a
    trajectory, :meth:`check` validates it, :meth:`step` records the sample and advances the ego 0.1 s
    (:meth:`brake` steps with :func:`stop_trajectory` instead). :attr:`done` after iteration N-2.
    """

    def __init__(self, scenario: Scenario, *, min_horizon_s: float = MIN_TRAJECTORY_HORIZON_S):
        n = scenario.num_iterations
        if n < 2:
            raise SimulationFailure(f'scenario {scenario.token} has {n} iterations, at least 2 are needed')
        self.scenario = scenario
        self.min_horizon_s = min_horizon_s
        h = scenario.history_len
        self.buffer = HistoryBuffer(scenario.ego_states[: h + 1], scenario.tracked_objects[: h + 1])
        self.iteration = 0
        self.ego = scenario.initial_ego_state
        self.fallback_ticks = 0
        self._times_us = np.zeros(n - 1, dtype=np.int64)
        self._states = np.zeros((n - 1, 11))
        self._observations, self._lights, self._trajectories = [], [], []

    @property
    def done(self) -> bool:
        return self.iteration >= self.scenario.num_iterations - 1

    @property
    def last_planning_us(self) -> int:
        """The time of the run's last planning tick (the one before :attr:`done`)."""
        return self.scenario.time_us_at(self.scenario.num_iterations - 2)

    @property
    def now_us(self) -> int:
        return self.scenario.time_us_at(self.iteration)

    def planner_initialization(self) -> PlannerInitialization:
        sc = self.scenario
        return PlannerInitialization(list(sc.route_roadblock_ids), sc.mission_goal, sc.map_api)

    def planner_input(self) -> PlannerInput:
        it = self.iteration
        return PlannerInput(
            it, self.now_us, list(self.buffer.ego), list(self.buffer.observations), self.scenario.lights_at(it)
        )

    def check(self, trajectory) -> None:
        check_trajectory(trajectory, self.now_us, self.min_horizon_s)

    def step(self, trajectory: Trajectory) -> None:
        """Record this iteration with ``trajectory`` (already checked) and advance the ego one tick."""
        it, now = self.iteration, self.now_us
        self.ego = self.ego.with_time(now)
        self._times_us[it] = now
        self._states[it] = self.ego.to_array()
        self._observations.append(self.scenario.objects_at(it))
        self._lights.append(self.scenario.lights_at(it))
        self._trajectories.append(trajectory)
        poses = reference_poses(trajectory, now)
        nxt = simulate_tracking(self._states[it][None], poses[None], 1)[0, 1]
        self.ego = EgoState.from_array(self.scenario.time_us_at(it + 1), nxt)
        self.buffer.append(self.ego, self.scenario.objects_at(it + 1))
        self.iteration += 1

    def brake(self) -> None:
        """Advance one tick without a planner trajectory: brake to a stop."""
        self.fallback_ticks += 1
        self.step(stop_trajectory(self.ego.with_time(self.now_us), self.min_horizon_s))

    def history(self, planner_name: str, timing: dict | None = None) -> SimulationHistory:
        k = self.iteration
        return SimulationHistory(
            self.scenario.token,
            planner_name,
            self._times_us[:k],
            self._states[:k],
            self._observations,
            self._lights,
            self._trajectories,
            self.scenario.map_api,
            timing=dict(timing or {}),
        )


def run_simulation(
    scenario: Scenario, planner: AbstractPlanner, *, min_horizon_s: float = MIN_TRAJECTORY_HORIZON_S
) -> SimulationHistory:
    """Closed-loop run of ``planner`` on ``scenario``; raises SimulationFailure naming what went wrong."""
    return finish_simulation(start_simulation(scenario, planner, min_horizon_s=min_horizon_s), planner)


def start_simulation(
    scenario: Scenario, planner: AbstractPlanner, *, min_horizon_s: float = MIN_TRAJECTORY_HORIZON_S
) -> ClosedLoop:
    """The closed loop of ``scenario`` with ``planner`` initialised, before its first tick."""
    loop = ClosedLoop(scenario, min_horizon_s=min_horizon_s)
    try:
        planner.initialize(loop.planner_initialization())
    except Exception as exc:
        raise SimulationFailure(f'planner {planner.name} failed to initialise: {type(exc).__name__}: {exc}') from exc
    return loop


def finish_simulation(loop: ClosedLoop, planner: AbstractPlanner) -> SimulationHistory:
    """Run the loop from its current tick to the end; raises SimulationFailure naming the iteration."""
    planner_s = sim_s = 0.0
    while not loop.done:
        t0 = time.perf_counter()
        try:
            trajectory = planner.compute_trajectory(loop.planner_input())
            loop.check(trajectory)
        except Exception as exc:
            raise planner_failure(loop, planner, exc) from exc
        t1 = time.perf_counter()
        loop.step(trajectory)
        sim_s += time.perf_counter() - t1
        planner_s += t1 - t0
    return loop.history(planner.name, timing={'planner_s': planner_s, 'sim_s': sim_s, 'steps': loop.iteration})


def planner_failure(loop: ClosedLoop, planner: AbstractPlanner, exc: Exception) -> SimulationFailure:
    """The failure of ``planner`` at the loop's current iteration."""
    return SimulationFailure(f'iteration {loop.iteration}: planner {planner.name}: {type(exc).__name__}: {exc}')
