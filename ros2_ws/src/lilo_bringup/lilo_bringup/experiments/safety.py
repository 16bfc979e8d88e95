"""``lilo experiment safety``: the paper's Table III on the rare types of ``test14-hard``.

Collision rate (share of scenarios with an at-fault collision, nuPlan's ``no_ego_at_fault_collisions``
below 1), TTC score (mean of ``time_to_collision_within_bound``) and the CLS-NR total, for PDM-Closed and
for LiloDriver with the initial memory (common types of ``learn14-hard``, evolved) against the evolved one
(the rare types added, evolved again). Same encoder as the lifelong protocol (common types only). Beside
them the strongest rivals (:mod:`lilo_bringup.experiments.rivals`): best fixed, chosen on ``train`` +
``learn14-hard``, and the oracle (each scenario's best library behavior by CLS-NR, in hindsight), each
scenario driven again with its behavior for the collision and TTC columns.
"""

from __future__ import annotations

import numpy as np

from lilo_bringup.experiments import memory_steps, rivals
from lilo_bringup.experiments.common import RARE_TYPES, Experiment, common_types, markdown_table, token_scores
from lilo_bringup.experiments.lifelong import common_encoder_path


def safety_row(results: list[dict], total: float | None) -> dict[str, float | None]:
    """The row of runs ``results`` (the runner's, or :func:`rivals.drives`'); ``total``: their CLS-NR."""
    ok = [r for r in results if r['status'] == 'ok']
    if not ok:
        return {'collision_rate': None, 'ttc': None, 'total': None, 'n': 0}
    return {
        'collision_rate': float(np.mean([r['metrics']['no_ego_at_fault_collisions'] < 1.0 for r in ok])),
        'ttc': float(np.mean([r['metrics']['time_to_collision_within_bound'] for r in ok])),
        'total': total,
        'n': len(ok),
    }


def _summary_row(summary: dict) -> dict[str, float | None]:
    return safety_row(summary['results'], summary['final_score'])


def run(exp: Experiment, command: str) -> dict:
    from lilo_memory.rivals import oracle_behaviors

    exp.ensure_splits(('train', 'learn14-hard', 'test14-hard'))
    types = exp.sizes.types or [*common_types(), *RARE_TYPES.values()]
    rare = [t for t in RARE_TYPES.values() if t in types]
    scored = exp.refs('test14-hard', rare)
    rows = {'PDM-Closed': _summary_row(exp.evaluate('pdm_closed', 'pdm_closed', 'test14-hard', scored))}
    path, lilo = None, {}
    for label, add_types in (('initial', [t for t in common_types() if t in types]), ('evolved', rare)):
        path = memory_steps.phase(exp, exp.out / f'memory_safety_{label}.db', path, common_encoder_path())
        options = exp.lilodriver_options(path)
        memory_steps.add(exp, path, 'learn14-hard', add_types)
        memory_steps.evolve(exp, path)
        summary = exp.evaluate(f'safety_{label}', 'lilodriver', 'test14-hard', scored, options)
        rows[f'LiloDriver ({label})'] = _summary_row(summary)
        lilo[f'LiloDriver ({label})'] = rivals.percent(token_scores(summary))
    choice = rivals.choose(exp)
    table, library = rivals.table(exp, choice, 'test14-hard', scored)
    types_of = {r.token: r.scenario_type for r in scored}
    for label, chosen_scores in lilo.items():  # CLS-NR − best fixed, paired on the same rare scenes
        rows[label]['vs_best_fixed'] = rivals.versus(chosen_scores, table, library, types_of)['vs_best_fixed']
    chosen = {
        f'best fixed (`{choice.name}`, chosen on train + learn14-hard)': dict.fromkeys(library, choice.fixed),
        'oracle (per-scenario best in hindsight; not a planner)': oracle_behaviors(library, choice.order),
    }
    for label, behavior_of in chosen.items():
        total = float(np.mean([library[t][b] for t, b in behavior_of.items()]))
        rows[label] = safety_row(rivals.drives(exp, scored, behavior_of), total)
    lines = [f'## Rare types of test14-hard ({", ".join(rare)})', '']
    lines += markdown_table(
        ['planner', 'scenarios', 'collision rate', 'TTC score', 'CLS-NR total', 'CLS-NR − best fixed [95 % CI]'],
        [
            [k, v['n'], v['collision_rate'], v['ttc'], v['total']]
            + [rivals.difference_text(v['vs_best_fixed']) if 'vs_best_fixed' in v else '']
            for k, v in rows.items()
        ],
    )
    lines += [
        '',
        'Collision rate: share of scenarios with an at-fault collision; TTC score in [0, 1]. Best fixed and the '
        "oracle: each scenario driven again with its library behavior (the oracle's is its best CLS-NR, ties to "
        'the earlier behavior, so it is not the lowest collision rate possible). CLS-NR − best fixed: paired on '
        'the same scenarios, with its 95 % bootstrap interval.',
    ]
    return exp.finish({'rows': rows, 'rivals': {'test14-hard': table.to_dict()}}, lines, command)
