"""``lilo experiment main``: the paper's Table I on held-out scenarios.

Log replay (the expert), IDM, PDM-Closed (default behavior) and LiloDriver with its initial memory (built
and evolved on ``train``) and with its evolved memory (``train`` + ``learn14-hard``, evolved again), each
scored on ``val14`` and ``test14-hard``. The gap between PDM-Closed and LiloDriver is explained with the
memory's own view: which clusters proved a behavior, and how often the decisions followed it.

Beside them the strongest non-adaptive rivals (:mod:`lilo_bringup.experiments.rivals`): best fixed, one
library behavior chosen on the learning splits, and the per-scenario oracle (hindsight, not a planner), with
the share of the oracle's headroom over best fixed that each LiloDriver captures and its regret per type.
"""

from __future__ import annotations

from lilo_bringup.experiments import memory_steps, rivals
from lilo_bringup.experiments.common import SCORED_SPLITS, Experiment, markdown_table, token_scores
from lilo_bringup.experiments.diagnostics import decision_stats
from lilo_memory.rivals import markdown_lines

BASELINES = (('log replay (expert)', 'log_replay'), ('IDM', 'idm'), ('PDM-Closed', 'pdm_closed'))


def run(exp: Experiment, command: str) -> dict:
    exp.ensure_splits(('train', 'learn14-hard', *SCORED_SPLITS))
    scored = {split: exp.refs(split) for split in SCORED_SPLITS}
    rows: dict[str, dict[str, float | None]] = {}
    defaults: dict[str, dict[str, float]] = {}
    for label, planner in BASELINES:
        summaries = {s: exp.evaluate(planner, planner, s, refs) for s, refs in scored.items()}
        rows[label] = {s: summaries[s]['final_score'] for s in SCORED_SPLITS}
        if planner == 'pdm_closed':
            defaults = {s: token_scores(summaries[s]) for s in SCORED_SPLITS}

    # the initial memory: train added and evolved, scored; the evolved one: a copy of it with learn14-hard
    # added, evolved again (reusing every simulation of the first from the cache), scored
    chain, path, lilo_scores = {}, None, {}
    for label, split, name in (
        ('LiloDriver (initial)', 'train', 'memory_initial.db'),
        ('LiloDriver (evolved)', 'learn14-hard', 'memory.db'),
    ):
        path = memory_steps.phase(exp, exp.out / name, path)
        memory_steps.add(exp, path, split)
        memory_steps.evolve(exp, path)
        options = exp.lilodriver_options(path)
        tag = 'lilodriver_' + label.split('(')[1].rstrip(')')
        summaries = {s: exp.evaluate(tag, 'lilodriver', s, refs, options) for s, refs in scored.items()}
        rows[label] = {s: summaries[s]['final_score'] for s in SCORED_SPLITS}
        lilo_scores[label] = {s: token_scores(summaries[s]) for s in SCORED_SPLITS}
        chain[label] = {s: decision_stats(summaries[s]['results'], defaults[s]) for s in SCORED_SPLITS}
        chain[label]['memory'] = memory_steps.info(path)

    # the rivals, after the memories: their grid search has simulated most library pairs of the learning splits
    choice = rivals.choose(exp)
    tables, scores = {}, {}
    for s, refs in scored.items():
        tables[s], scores[s] = rivals.table(exp, choice, s, refs)
    fixed_label = f'best fixed (`{choice.name}`, chosen on train + learn14-hard)'
    rows[fixed_label] = {s: tables[s].rows['total'].best_fixed for s in SCORED_SPLITS}
    rows['best per type (chosen on train + learn14-hard)'] = {
        s: tables[s].rows['total'].best_per_type for s in SCORED_SPLITS
    }
    rows['oracle (per-scenario best in hindsight; not a planner)'] = {
        s: tables[s].rows['total'].oracle for s in SCORED_SPLITS
    }
    types = {r.token: r.scenario_type for refs in scored.values() for r in refs}
    against = {
        label: {s: rivals.versus(rivals.percent(lilo[s]), tables[s], scores[s], types) for s in SCORED_SPLITS}
        for label, lilo in lilo_scores.items()
    }

    lines = ['## CLS-NR (0-100) on held-out splits', '']
    lines += markdown_table(['planner', *SCORED_SPLITS], [[k, *v.values()] for k, v in rows.items()])
    pdm, evo, fixed = rows['PDM-Closed'], rows['LiloDriver (evolved)'], rows[fixed_label]
    lines += [
        '',
        '## Against the strongest rivals',
        '',
        f'Best fixed is `{choice.fixed}` (mean {choice.learning_mean:.2f} on train + learn14-hard, '
        f"{len(choice.order)} library behaviors); the oracle is each scenario's best of the same behaviors. "
        'Headroom share: (LiloDriver − best fixed) / (oracle − best fixed); regret: oracle − LiloDriver; '
        '− best fixed: the paired difference on the same scenarios with its 95 % bootstrap interval.',
        '',
    ]
    lines += markdown_table(
        [
            'planner',
            *(f'{s} − best fixed [95 % CI]' for s in SCORED_SPLITS),
            *(f'{s} headroom share' for s in SCORED_SPLITS),
            *(f'{s} regret' for s in SCORED_SPLITS),
        ],
        [
            [label, *(rivals.difference_text(v[s]['vs_best_fixed']) for s in SCORED_SPLITS)]
            + [rivals.share_text(v[s]['headroom_share']) for s in SCORED_SPLITS]
            + [v[s]['regret'].get('total') for s in SCORED_SPLITS]
            for label, v in against.items()
        ],
    )
    regret_types = sorted({t for v in against['LiloDriver (evolved)'].values() for t in v['regret'] if t != 'total'})
    lines += ['', 'Mean regret per type of LiloDriver (evolved):', '']
    lines += markdown_table(
        ['type', *SCORED_SPLITS],
        [[t, *(against['LiloDriver (evolved)'][s]['regret'].get(t) for s in SCORED_SPLITS)] for t in regret_types],
    )
    for s in SCORED_SPLITS:
        lines += ['', f'### The rivals per type on {s}', '']
        lines += markdown_lines(tables[s], s)
    lines += [
        '',
        '## Targets',
        '',
        f'- evolved ≥ PDM-Closed + 3 on test14-hard: {_delta(evo, pdm, "test14-hard")}',
        f'- evolved not below PDM-Closed on val14: {_delta(evo, pdm, "val14")}',
        f'- evolved ≥ best fixed + 3 on test14-hard: {_delta(evo, fixed, "test14-hard")}; paired, 95 % CI: '
        + rivals.difference_text(against['LiloDriver (evolved)']['test14-hard']['vs_best_fixed']),
        f'- evolved ≥ best fixed on val14: {_delta(evo, fixed, "val14")}; paired, 95 % CI: '
        + rivals.difference_text(against['LiloDriver (evolved)']['val14']['vs_best_fixed']),
        '- evolved captures ≥ 50 % of the headroom on test14-hard: '
        + rivals.share_text(against['LiloDriver (evolved)']['test14-hard']['headroom_share']),
        '',
        '## Where the chain wins or loses points',
        '',
    ]
    for label, stats in chain.items():
        mem = stats['memory']
        lines.append(
            f'- {label}: {mem.get("records")} records, {len(mem.get("clusters", []))} clusters, '
            f'{sum(1 for c in mem.get("clusters", []) if c.get("proven_behavior"))} with a proven behavior.'
        )
        for s in SCORED_SPLITS:
            lines.append(f'  - {s}: ' + stats[s]['summary'])
    payload = {
        'rows': rows,
        'chain': chain,
        'rivals': {s: tables[s].to_dict() for s in SCORED_SPLITS},
        'against_rivals': against,
    }
    return exp.finish(payload, lines, command)


def _delta(a: dict, b: dict, split: str) -> str:
    if a[split] is None or b[split] is None:
        return 'not measured'
    return f'{a[split]:.2f} vs {b[split]:.2f} ({a[split] - b[split]:+.2f})'
