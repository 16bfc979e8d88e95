"""LiloDriverPlanner: the four stages composed into one ``AbstractPlanner``.

At the scenario start and then every ``decision_period_s`` of simulated time (15 s, the paper's reasoning
period) the planner builds the scene tensors from its own inputs (lilo_perception), embeds them
(lilo_encoder's ``SceneEmbedder``), retrieves the nearest experiences and the cluster's proven behavior from
the memory, and asks the reasoner which behavior to drive with; every 0.1 s in between PDM-Closed plans with
the behavior last chosen (``PDMClosedPlanner.set_behavior``). Each decision is recorded
(:class:`DecisionRecord`), so that the scenario result can say what was retrieved, what was chosen and why.

The memory and the reasoner are passed in: anything with ``search(embedding, k) -> Retrieval``
(lilo_memory's ``MemoryBank``) and ``decide(description, retrieval) -> Decision`` (lilo_reasoner's
``Reasoner``: ``behavior``, ``rationale``, ``backend``, ``model``, ``prompt_hash``, ``fallback``), so the
direct run and the node graph share this code.
"""

from __future__ import annotations

import math
import time
from collections import defaultdict
from dataclasses import asdict, dataclass
from typing import Protocol

import numpy as np

from lilo_common.planning import AbstractPlanner, PlannerInitialization, PlannerInput, Trajectory
from lilo_memory.retrieval import Retrieval
from lilo_planner.behavior import BehaviorParameters
from lilo_planner.pdm.planner import PDMClosedPlanner, PDMOptions

DECISION_PERIOD_S = 15.0
NEIGHBOURS_K = 8
#: Seconds a new scenario waits at most for the previous answer to finish (its deadline and rationale_s bound it).
SETTLE_S = 10.0


class Memory(Protocol):
    def search(self, embedding: np.ndarray, k: int) -> Retrieval: ...


class Reasoner(Protocol):
    def decide(self, description: str, retrieval: Retrieval): ...


class NoMemory:
    """The "without memory" ablation: every look-up is empty (no few-shot examples, no proven behavior),
    so the reasoner chooses among the presets alone."""

    def search(self, embedding: np.ndarray, k: int) -> Retrieval:
        return Retrieval((), -1, None, 0.0)


@dataclass(frozen=True)
class DecisionRecord:
    """One reasoning step as the scenario result stores it (plain JSON types only)."""

    time_s: float  # simulated time since the scenario start
    iteration: int
    cluster_id: int
    proven_behavior: str | None  # identity of the cluster's proven behavior
    neighbours: list[dict]  # token, type, distance, cluster, best behavior, best and default score
    candidates: list[str]  # behavior identities the reasoner chose among
    behavior: str  # the chosen behavior's identity
    parameters: dict  # the chosen BehaviorParameters.to_dict()
    rationale: str
    backend: str
    model: str
    prompt_hash: str
    fallback_reason: str | None  # why memory_vote stood in for the configured backend
    latency_ms: dict  # perception, encoder, retrieval, decision

    def to_dict(self) -> dict:
        return asdict(self)


def _score(value: float) -> float | None:
    """A neighbour's score for the record: None where it was never simulated (NaN; JSON has no NaN)."""
    return round(float(value), 4) if math.isfinite(value) else None


def neighbour_dict(n) -> dict:
    return {
        'token': n.scenario_token,
        'scenario_type': n.scenario_type,
        'distance': round(float(n.distance), 6),
        'cluster_id': int(n.cluster_id),
        'best_behavior': n.best_behavior.identity,
        'best_score': _score(n.best_score),
        'default_score': _score(n.default_score),
    }


def _identity(candidate) -> str:
    behavior = getattr(candidate, 'behavior', candidate)  # a reasoner Candidate or a BehaviorParameters
    return behavior.identity if isinstance(behavior, BehaviorParameters) else str(candidate)


def _candidates(reasoner, decision, retrieval: Retrieval) -> list[str]:
    """The behaviors the decision chose among: the decision's own list, else the reasoner's rule."""
    found = getattr(decision, 'candidates', None)
    if found is None:
        from lilo_reasoner.candidates import build_candidates

        found = build_candidates(retrieval, getattr(reasoner, 'presets', None))
    return [_identity(c) for c in found]


def _fallback(decision) -> str | None:
    reason = getattr(decision, 'fallback', '') or ''
    detail = getattr(decision, 'fallback_detail', '') or ''
    return (f'{reason}: {detail}' if detail else reason) or None


class LiloDriverPlanner(AbstractPlanner):
    """PDM-Closed whose behavior the memory and the reasoner choose (see the module docstring)."""

    def __init__(
        self,
        memory: Memory,
        reasoner: Reasoner,
        embedder,
        *,
        decision_period_s: float = DECISION_PERIOD_S,
        k: int = NEIGHBOURS_K,
        options: PDMOptions | None = None,
        name: str = 'lilodriver',
    ):
        self.memory = memory
        self.reasoner = reasoner
        self.embedder = embedder
        self.perception = embedder.perception
        self.decision_period_us = int(round(decision_period_s * 1e6))
        self.k = int(k)
        self.pdm = PDMClosedPlanner(options=options or PDMOptions())
        self.name = name
        self.decisions: list[DecisionRecord] = []
        self.timings: dict[str, list[float]] = defaultdict(list)  # seconds per call, per stage

    def initialize(self, initialization: PlannerInitialization) -> None:
        from lilo_perception.map_index import map_index_for

        self._init = initialization
        self.index = map_index_for(
            initialization.map_api, self.perception.dense_spacing_m, self.perception.crosswalk_points
        )
        self.pdm.initialize(initialization)
        # The previous scenario's answer may still be writing its rationale after a timeout; in this worker the
        # next scenario starts at once and its first decision would fall back as `busy`. A car has no scenario
        # start: this wait is the evaluation's, bounded by the answer's own limits (deadline + rationale_s).
        idle = getattr(self.reasoner, 'idle', None)
        if idle is not None:
            idle(timeout=SETTLE_S)
        self.decisions = []
        self._start_us: int | None = None
        self._last_decision_us: int | None = None

    def compute_trajectory(self, planner_input: PlannerInput) -> Trajectory:
        self._decide_if_due(planner_input)
        t0 = time.perf_counter()
        trajectory = self.pdm.compute_trajectory(planner_input)
        self.timings['planner_step'].append(time.perf_counter() - t0)
        return trajectory

    def fixed_drive(self, planner_input: PlannerInput, last_time_us: int) -> str | None:
        """Make the first tick's decision now (before :meth:`compute_trajectory` plans it); when no other
        decision falls before ``last_time_us``, the run's last planning tick, the rest is PDM-Closed with the
        chosen behavior, so the key is that planner's (:func:`~lilo_planner.pdm.planner.drive_key`), else None
        (lilo_sim_bridge.evaluation.drives; ``test_drive_cache.py`` checks that the two drive alike)."""
        record = self._decide_if_due(planner_input)
        if record is None or last_time_us - planner_input.time_us >= self.decision_period_us:
            return None
        return self.pdm.fixed_drive(planner_input, last_time_us)

    def _decide_if_due(self, planner_input: PlannerInput) -> DecisionRecord | None:
        """Decide on this tick when the period has passed since the last decision (or none was made); the record."""
        now = planner_input.time_us
        if self._start_us is None:
            self._start_us = now
        # A decision on this tick's scene drives this tick on, as in the node graph, where the planner waits
        # for the reasoner's command on a decision frame before planning it.
        if self._last_decision_us is not None and now - self._last_decision_us < self.decision_period_us:
            return None
        self._last_decision_us = now
        return self.decide(planner_input)

    def decide(self, planner_input: PlannerInput) -> DecisionRecord:
        """Perceive, embed, retrieve and reason once; switch PDM-Closed to the chosen behavior."""
        from lilo_encoder.inference import stack_tensors
        from lilo_perception.motion_description import describe_scene
        from lilo_perception.scene_tensors import build_scene_tensors

        laps: dict[str, float] = {}
        t = time.perf_counter()

        def lap(stage: str) -> None:
            nonlocal t
            now = time.perf_counter()
            laps[stage] = now - t
            self.timings[stage].append(now - t)
            t = now

        scene = build_scene_tensors(
            self.index,
            planner_input.ego_history,
            planner_input.observation_history,
            planner_input.traffic_lights,
            self._init.route_roadblock_ids,
            self.perception,
        )
        description = describe_scene(scene, self.perception)
        lap('perception')
        embedding = self.embedder.embed_batch(stack_tensors([scene]))[0][0]
        lap('encoder')
        retrieval = self.memory.search(embedding, self.k)
        lap('retrieval')
        decision = self.reasoner.decide(description, retrieval)
        lap('decision')
        # until the behavior was known (the id token); 'decision' also waits for the rationale
        self.timings['choice'].append(float(decision.latency_ms) * 1e-3)
        behavior: BehaviorParameters = decision.behavior
        self.pdm.set_behavior(behavior)
        record = DecisionRecord(
            time_s=round((planner_input.time_us - self._start_us) * 1e-6, 3),
            iteration=int(planner_input.iteration),
            cluster_id=int(retrieval.cluster_id),
            proven_behavior=retrieval.proven_behavior.identity if retrieval.proven_behavior else None,
            neighbours=[neighbour_dict(n) for n in retrieval.neighbours],
            candidates=_candidates(self.reasoner, decision, retrieval),
            behavior=behavior.identity,
            parameters=behavior.to_dict(),
            rationale=str(decision.rationale),
            backend=str(decision.backend),
            model=str(getattr(decision, 'model', '')),
            prompt_hash=str(getattr(decision, 'prompt_hash', '')),
            fallback_reason=_fallback(decision),
            latency_ms={k: round(v * 1e3, 3) for k, v in laps.items()},
        )
        self.decisions.append(record)
        return record
