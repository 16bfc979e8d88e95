"""The strongest non-adaptive rivals in every experiment table: best fixed and the oracle (issue 23).

- **best fixed**: the one behavior of the shared library (the experiment's grid, then the presets) with the
  best mean CLS-NR on the learning splits (``train`` + ``learn14-hard``), chosen before any scored split is
  looked at, then scored on ``val14`` / ``test14-hard``. The ledger counts it as tuned on the learning
  splits' tokens;
- **oracle**: each scored scenario's best behavior of the same library, in hindsight: the ceiling of any
  chooser, not a planner;
- for LiloDriver: the share of the oracle's headroom over best fixed that it captures and its mean regret
  (oracle − chosen) per type.

Every (scenario, behavior) simulation is kept under ``OUT/library/<split>/`` (resumed on a rerun) and is
first looked up in the experiment's memories (``lilo memory evolve --cache-from``), so the grid search's
simulations of the learning splits are not run twice. The learning splits need every behavior (best fixed is
the best mean); a scored split only its scenarios' oracles and the behaviors chosen on the learning splits,
so there each scenario is resolved to its oracle (:mod:`lilo_memory.rivals`): the library order is driven
until the first behavior at the ceiling, and best fixed and the type's best per type beside it: at the
default size of seed 1225, 4,044 of test14-hard's 7,840 (scenario, behavior) pairs and 1,768 of val14's,
with every table the same to the digit. On a scored split the library also shares the drives
of ``OUT/drives`` (:mod:`lilo_sim_bridge.evaluation.drives`) with the evaluations: it takes the behaviors
PDM-Closed and LiloDriver drove, and keeps every drive it simulates, so that a later LiloDriver evaluation
and the safety table's runs of best fixed and the oracle simulate nothing the library has. The arithmetic is
:mod:`lilo_memory.rivals`.
"""

from __future__ import annotations

from dataclasses import dataclass

from lilo_bringup.experiments import memory_steps
from lilo_bringup.experiments.common import DRIVES_DIR, LEARN_SPLITS, Experiment
from lilo_common.errors import ConfigError


@dataclass(frozen=True)
class Choice:
    """Best fixed and the best per type, chosen on the learning splits."""

    order: tuple[str, ...]
    fixed: str
    per_type: dict[str, str]
    learning_mean: float  # best fixed's mean on the learning splits

    @property
    def name(self) -> str:
        return self.fixed.split('@', maxsplit=1)[0]


def _behaviors(exp: Experiment):
    from lilo_memory.library import behavior_library

    return behavior_library(exp.sizes.grid)


def _scores(exp: Experiment, split: str, refs, drives=None, needed=None) -> dict[str, dict[str, float]]:
    from lilo_memory.library_runs import library_scores

    caches = tuple(memory_steps.other_memories(exp, exp.out / 'library'))
    with exp.timed('library'):
        return library_scores(
            refs,
            exp.data,
            _behaviors(exp),
            exp.out / 'library' / split,
            workers=exp.workers or 1,
            cache_from=caches,
            progress=False,
            use_ray=exp.ray is not None,
            ray_address=None if exp.ray in (None, 'local') else exp.ray,
            drives=drives,
            rivals=needed,
        )


def choose(exp: Experiment) -> Choice:
    """Best fixed and the best per type on ``train`` + ``learn14-hard`` (the ledger records them as tuned)."""
    from lilo_memory.rivals import best_fixed, best_per_type, means

    order = tuple(b.identity for b in _behaviors(exp))
    pooled: dict[str, dict[str, float]] = {}
    types: dict[str, str] = {}
    for split in LEARN_SPLITS:
        refs = exp.learned(split, exp.refs(split))
        pooled |= _scores(exp, split, refs)
        types |= {r.token: r.scenario_type for r in refs}
    if not pooled:
        raise ConfigError(f'{exp.name}: no learning scenarios to choose best fixed on')
    fixed = best_fixed(pooled, order)
    return Choice(order, fixed, best_per_type(pooled, types, order), means(pooled, order)[fixed])


def table(exp: Experiment, choice: Choice, split: str, refs):
    """(the rivals' table of a scored split, its library scores {token: {behavior: CLS-NR}}): the learning
    splits' choices scored there, and the oracle; the split's tokens go into the ledger as scored."""
    from lilo_memory.rivals import rival_behaviors, rival_table

    exp.scoring(split, refs)
    types = {r.token: r.scenario_type for r in refs}
    scores = _scores(exp, split, refs, exp.out / DRIVES_DIR, rival_behaviors(types, choice.fixed, choice.per_type))
    return rival_table(scores, types, choice.order, choice.fixed, choice.per_type, ' + '.join(LEARN_SPLITS)), scores


def drives(exp: Experiment, refs, behavior_of: dict[str, str]) -> list[dict]:
    """Each scenario of ``refs`` with its behavior's run (``behavior_of``: token -> identity), with every sub-score
    of the run (the library's scores are CLS-NR alone, and the safety table needs the collisions and TTC):
    from ``OUT/drives``, where the library of a scored split keeps them, else driven again and kept there."""
    from lilo_sim_bridge.evaluation.behaviors import behaviors_task, evaluate_behaviors, task_drive_key
    from lilo_sim_bridge.evaluation.drives import DriveCache

    cache = DriveCache(exp.out / DRIVES_DIR)
    by_identity = {b.identity: b for b in _behaviors(exp)}
    chosen = {r.token: by_identity[behavior_of[r.token]] for r in refs}
    keys = {token: task_drive_key(b) for token, b in chosen.items()}
    log_names = {r.token: r.log_name for r in refs}
    results: list[dict] = []
    tasks = []
    for r in refs:
        drive = cache.get(r.token, r.log_name, keys[r.token])
        if drive is None:
            tasks.append(behaviors_task(r, exp.maps_root, [chosen[r.token]], drives=True))
        else:
            results.append({'token': r.token, 'behavior': chosen[r.token].to_dict(), 'status': 'ok', **drive})

    def keep(runs: list[dict]) -> None:
        for run in runs:
            if 'drive' in run:
                cache.put(run['token'], log_names[run['token']], {keys[run['token']]: run['drive']})
        results.extend(runs)

    ray_address = None if exp.ray in (None, 'local') else exp.ray
    if tasks:
        with exp.timed('library'):
            evaluate_behaviors(tasks, keep, exp.workers or 1, exp.ray is not None, ray_address)
    return sorted(results, key=lambda r: r['token'])


def versus(chosen: dict[str, float], rivals, scores, types: dict[str, str]) -> dict:
    """A chooser against the rivals on one split: its mean, the headroom share it captures, its regret per
    type, and its paired difference from best fixed on the same scenarios with a 95 % bootstrap interval
    (``vs_best_fixed``; None without scenarios). ``chosen``: its CLS-NR (0-100) per token."""
    from lilo_memory.rivals import headroom_share, paired_difference, regret

    total = rivals.rows['total']
    mean = sum(chosen.values()) / len(chosen) if chosen else None
    fixed = {t: per[rivals.fixed_behavior] for t, per in scores.items()}
    return {
        'score': mean,
        'headroom_share': headroom_share(mean, total.best_fixed, total.oracle),
        'regret': regret(chosen, scores, types),
        'vs_best_fixed': paired_difference(chosen, fixed) if chosen else None,
    }


def percent(token_scores: dict[str, float]) -> dict[str, float]:
    """The runner's 0-1 per-token scores as 0-100."""
    return {t: 100.0 * s for t, s in token_scores.items()}


def share_text(share: float | None) -> str:
    return '–' if share is None else f'{100.0 * share:.0f} %'


def difference_text(diff: dict | None) -> str:
    """A paired difference as ``+2.27 [+0.08, +4.44]`` (mean [interval]); ``–`` where nothing was compared."""
    if not diff:
        return '–'
    return f'{diff["mean"]:+.2f} [{diff["low"]:+.2f}, {diff["high"]:+.2f}]'
