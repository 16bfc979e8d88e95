"""Evolving the memory: cluster the records, then prove a behavior per changed cluster (Algorithm 1).

:func:`update_clusters` clusters what is not clustered yet: the first time in batch (fixing the density
parameters by the rule of :mod:`lilo_memory.clustering`, or the configured ones), afterwards incrementally.
:func:`evolve` then, for every cluster whose membership changed since it was last evolved:

1. splits its members into tuning and validation scenarios by a seeded hash of the token (a member keeps
   its role as the cluster grows; at least ``min_validation`` validation members, else the default stays);
2. searches the grid on the tuning members (every candidate on every member, or successive halving);
3. accepts the winner ``P_k*`` only if it beats the default on the validation members by ``margin`` CLS-NR
   points, and (forgetting guard) only if it does not score below the cluster's previous proven behavior on
   that behavior's validation scenarios; otherwise the previous proven behavior stays if it still beats the
   default by the margin, else the default.

Every (scenario, behavior, code version) result is cached in the memory as soon as it arrives, so nothing
is simulated twice and a killed evolve resumes where it stopped. Simulations run through
:mod:`lilo_sim_bridge.evaluation.behaviors` on the local process pool or Ray.
"""

from __future__ import annotations

import hashlib
import logging
import os
import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path

import numpy as np

from lilo_common.errors import ConfigError
from lilo_memory.bank import NOISE, ClusterInfo, MemoryBank, SimResult
from lilo_memory.clustering import IncrementalDBSCAN, batch_dbscan, density_rule, stable_labels
from lilo_memory.experiences import resolve_ref
from lilo_memory.grid import Grid, full_search, load_grid, successive_halving
from lilo_memory.lock import writing
from lilo_planner.behavior import BehaviorParameters, get_preset
from lilo_sim_bridge.evaluation.results import to_percent

log = logging.getLogger('lilo_memory')


def update_clusters(bank: MemoryBank) -> list[tuple[str, dict]]:
    """Cluster the records not clustered yet (batch the first time, then incrementally); returns the events."""
    n = len(bank)
    cfg = bank.config
    if bank.eps is None:
        if n < 3:
            return []
        eps, min_samples = density_rule(bank.embeddings(), cfg.eps_quantile)
        rule = 'k-distance knee, min_samples = max(3, round(ln n))'
        if cfg.eps is not None:
            eps, rule = cfg.eps, 'configured eps'
        if cfg.min_samples is not None:
            min_samples = cfg.min_samples
        bank.set_density(eps, min_samples, f'{rule} (n = {n})')
        labels, core = batch_dbscan(bank.embeddings(), bank.eps, bank.min_samples)
        labels, events = stable_labels(labels, np.full(n, NOISE), 0)
        next_id = int(labels.max()) + 1 if (labels >= 0).any() else 0
        bank.save_clustering(labels, core, events, next_id)
        return events
    done = bank.clustered_rows
    if done >= n:
        return []
    vectors = bank.embeddings()
    state = IncrementalDBSCAN.from_state(
        vectors[:done], bank.labels[:done], bank.core[:done], bank.eps, bank.min_samples
    )
    state.next_id = max(state.next_id, bank.next_cluster_id)
    for v in vectors[done:]:
        state.insert(v)
    bank.save_clustering(state.labels, state.core, state.events, state.next_id)
    return state.events


@dataclass
class SimulationStats:
    simulated: int = 0
    cache_hits: int = 0
    failed: int = 0
    seconds: float = 0.0


@dataclass
class CachedSimulator:
    """CLS-NR (0-100) of (scenario, behavior) pairs, from the memory's cache or by simulation.

    ``cache_from``: other memory files whose caches are read (never written) before simulating. A result is
    taken only for the same scenario (token and log name) and the same code version, and is copied into this
    memory as if simulated here: simulation is deterministic, so the memory ends up exactly as without them,
    only sooner (experiments that build several memories of the same scenarios share their simulations)."""

    bank: MemoryBank
    data_dir: str
    workers: int = 1
    use_ray: bool = False
    ray_address: str | None = None
    share: bool = True
    cache_from: tuple[str, ...] = ()
    stats: SimulationStats = field(default_factory=SimulationStats)

    def scores(self, behaviors: list[BehaviorParameters], tokens: list[str]) -> dict[tuple[str, str], float]:
        from lilo_common.dataset import maps_root
        from lilo_sim_bridge.evaluation.behaviors import behaviors_task, evaluate_behaviors

        out: dict[tuple[str, str], float] = {}
        missing: dict[str, list[BehaviorParameters]] = {}
        for token in tokens:
            for b in behaviors:
                hit = self.bank.cached(token, b)
                if hit is None:
                    missing.setdefault(token, []).append(b)
                else:
                    self.stats.cache_hits += 1
                    out[token, b.value_hash] = _score(hit)
        if missing and self.cache_from:
            self._borrow(missing, out)
        if not missing:
            return out
        root = maps_root(self.data_dir)
        tasks = []
        # one behavior per task: each result is committed the moment it arrives (a kill loses only the
        # simulations in flight); a worker still shares a scenario's load and PDMShared across its tasks
        for token, todo in missing.items():
            ref = resolve_ref(self.bank, token, self.data_dir)
            tasks += [behaviors_task(ref, root, [b], share=self.share) for b in todo]
        code = self.bank.code_version
        t0 = time.perf_counter()

        def on_result(results: list[dict]) -> None:
            cached = []
            for r in results:
                b = BehaviorParameters.from_dict(r['behavior'])
                ok = r['status'] == 'ok'
                score = to_percent(r['score']) if ok else None
                metrics = r.get('metrics', {}) if ok else {'reason': r.get('reason', '')}
                cached.append(SimResult(r['token'], b, code, r['status'], score, metrics))
                self.stats.failed += not ok
            self.bank.put_results(cached)  # durable before anything else happens
            for c in cached:
                out[c.token, c.behavior.value_hash] = _score(c)
            self.stats.simulated += len(cached)

        evaluate_behaviors(tasks, on_result, self.workers, self.use_ray, self.ray_address)
        self.stats.seconds += time.perf_counter() - t0
        return out

    @cached_property
    def _others(self) -> list[MemoryBank]:
        """The ``cache_from`` memories, opened read-only once, the first time a pair is missing."""
        mine = Path(self.bank.path).resolve()
        return [MemoryBank.open(p, readonly=True) for p in self.cache_from if Path(p).resolve() != mine]

    def _borrow(self, missing: dict[str, list[BehaviorParameters]], out: dict[tuple[str, str], float]) -> None:
        """Move the pairs other memories hold from ``missing`` into this memory's cache and ``out``."""
        borrowed: list[SimResult] = []
        for other in self._others:
            for token in list(missing):
                row, mine = other.row_of.get(token), self.bank.row_of[token]
                if row is None or other.refs[row][0] != self.bank.refs[mine][0]:
                    continue
                todo = []
                for b in missing[token]:
                    hit = other.cached(token, b, self.bank.code_version)
                    (todo if hit is None else borrowed).append(b if hit is None else hit)
                if todo:
                    missing[token] = todo
                else:
                    del missing[token]
        if borrowed:
            self.bank.put_results(borrowed)
            for r in borrowed:
                out[r.token, r.behavior.value_hash] = _score(r)
            self.stats.cache_hits += len(borrowed)

    def means(self, behaviors: list[BehaviorParameters], tokens: list[str]) -> dict[str, float]:
        s = self.scores(behaviors, tokens)
        return {b.value_hash: float(np.mean([s[t, b.value_hash] for t in tokens])) for b in behaviors}


def _score(r: SimResult) -> float:
    return float(r.score) if r.status == 'ok' and r.score is not None else 0.0


def split_members(tokens: list[str], fraction: float, min_validation: int, seed: int) -> tuple[list[str], list[str]]:
    """(tuning, validation): validation = members whose seeded token hash falls below ``fraction`` (at least
    ``min_validation`` of the lowest hashes); both lists in hash order, which also orders halving's rungs."""
    ranked = sorted(tokens, key=lambda t: _unit_hash(seed, t))
    val = [t for t in ranked if _unit_hash(seed, t) < fraction]
    if len(val) < min_validation:
        val = ranked[:min_validation]
    return [t for t in ranked if t not in val], val


def _unit_hash(seed: int, token: str) -> float:
    return int.from_bytes(hashlib.sha256(f'{seed}:{token}'.encode()).digest()[:8], 'big') / 2.0**64


def evolve_cluster(bank: MemoryBank, cid: int, sim: CachedSimulator, grid: Grid, halving: bool) -> dict:
    """Prove a behavior for one cluster (module doc, steps 1-3); stores and returns the decision."""
    cfg = bank.config
    default = get_preset('default')
    info = bank.clusters[cid]
    # experiences stored without a log (the node's add service) cannot be simulated: retrieval only
    members = sorted(bank.tokens[i] for i in np.flatnonzero(bank.labels == cid) if bank.refs[i][1])
    tuning, val = split_members(members, cfg.validation_fraction, cfg.min_validation, cfg.seed)
    decision = {'cluster': cid, 'size': len(members), 'tuning': len(tuning), 'validation': len(val)}
    events: list[tuple[str, dict]] = []
    incumbent = info.proven
    old_val = [t for t in info.validation_tokens if t in bank.row_of]
    if not tuning:
        new = ClusterInfo(cid, len(members), info.members_hash, info.members_hash, None, 0.0, None, None, [], val)
        bank.save_cluster_decision(new, [('too_small', decision)])
        return {**decision, 'proven': None, 'reason': 'too few members to tune and validate'}
    search = successive_halving if halving else full_search
    if halving:
        best, _ = search(grid.candidates, tuning, sim.means, cfg.halving_start, cfg.halving_keep)
    else:
        best, _ = search(grid.candidates, tuning, sim.means)
    candidates = [b for b in (best, incumbent) if b is not None and b.value_hash != default.value_hash]
    candidates = list({b.value_hash: b for b in candidates}.values())
    val_means = sim.means([default, *candidates], val)
    old_means = sim.means(candidates, old_val) if incumbent is not None and old_val else {}
    chosen, reason = None, 'the grid found nothing better than the default on tuning'
    for b in candidates:
        gain = val_means[b.value_hash] - val_means[default.value_hash]
        if gain < cfg.margin:
            reason = f'{b.identity} beats the default by {gain:.2f} < margin {cfg.margin} on validation'
            continue
        if incumbent is not None and b.value_hash != incumbent.value_hash and old_means:
            if old_means[b.value_hash] < old_means[incumbent.value_hash]:
                reason = f'forgetting guard: {b.identity} scores below {incumbent.identity} on its old validation'
                events.append(('guard', {'cluster': cid, 'refused': b.identity, 'kept': incumbent.identity}))
                continue
        chosen, reason = b, 'beats the default on validation'
        break
    if incumbent is not None and (chosen is None or chosen.value_hash != incumbent.value_hash):
        events.append(
            ('replaced', {'cluster': cid, 'old': incumbent.identity, 'new': chosen.identity if chosen else None})
        )
    d_val = val_means[default.value_hash]
    p_val = val_means[chosen.value_hash] if chosen else d_val
    new = ClusterInfo(
        cid, len(members), info.members_hash, info.members_hash, chosen, p_val - d_val, d_val, p_val, tuning, val
    )
    bank.save_cluster_decision(new, [*events, ('evolved', {**decision, 'proven': chosen.identity if chosen else None})])
    return {
        **decision,
        'best_on_tuning': best.identity,
        'proven': chosen.identity if chosen else None,
        'default_validation_score': d_val,
        'proven_validation_score': p_val,
        'reason': reason,
    }


def evolve(
    bank: MemoryBank,
    data_dir,
    grid: str | Grid | None = None,
    halving: bool = False,
    workers: int | None = None,
    use_ray: bool = False,
    ray_address: str | None = None,
    share: bool = True,
    clusters: list[int] | None = None,
    cache_from: tuple[str, ...] = (),
) -> dict:
    """Cluster, then evolve every cluster whose membership changed (or ``clusters``); returns a report. The
    memory's writer lock is held throughout (:mod:`lilo_memory.lock`)."""
    grid = grid if isinstance(grid, Grid) else load_grid(grid)
    with writing(bank, f'lilo memory evolve --grid {grid.name}'):
        return _evolve(bank, data_dir, grid, halving, workers, use_ray, ray_address, share, clusters, cache_from)


def _evolve(bank, data_dir, grid, halving, workers, use_ray, ray_address, share, clusters, cache_from) -> dict:
    t0 = time.perf_counter()
    events = update_clusters(bank)
    sim = CachedSimulator(
        bank, str(data_dir), workers or os.cpu_count() or 1, use_ray, ray_address, share, tuple(cache_from)
    )
    todo = (
        clusters
        if clusters is not None
        else [c.id for c in bank.clusters.values() if c.evolved_members_hash != c.members_hash]
    )
    unknown = sorted(set(todo) - set(bank.clusters))
    if unknown:
        raise ConfigError(f'memory {bank.path} has no cluster {unknown} (clusters: {sorted(bank.clusters)})')
    decisions = []
    for cid in sorted(todo):
        before, t1 = sim.stats.simulated, time.perf_counter()
        decisions.append(evolve_cluster(bank, cid, sim, grid, halving))
        decisions[-1].update(simulated=sim.stats.simulated - before, seconds=time.perf_counter() - t1)
        log.info('cluster %d: %s', cid, decisions[-1]['reason'])
    seconds = time.perf_counter() - t0
    return {
        'grid': grid.name,
        'candidates': len(grid),
        'halving': halving,
        'workers': sim.workers,
        'cluster_events': [{'kind': k, **d} for k, d in events],
        'clusters_evolved': decisions,
        'simulated': sim.stats.simulated,
        'cache_hits': sim.stats.cache_hits,
        'failed': sim.stats.failed,
        'simulation_s': sim.stats.seconds,
        'seconds': seconds,
        'sims_per_min': 60.0 * sim.stats.simulated / sim.stats.seconds if sim.stats.seconds > 0 else None,
    }
