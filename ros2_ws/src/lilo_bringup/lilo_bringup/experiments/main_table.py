"""``lilo experiment main``: the paper's Table I on held-out scenarios.

Log replay (the expert), IDM, PDM-Closed (default behavior) and LiloDriver with its initial memory (built
and evolved on ``train``) and with its evolved memory (``train`` + ``learn14-hard``, evolved again), each
scored on ``val14`` and ``test14-hard``. The gap between PDM-Closed and LiloDriver is explained with the
memory's own view: which clusters proved a behavior, and how often the decisions followed it.
"""

from __future__ import annotations

from lilo_bringup.experiments import memory_steps
from lilo_bringup.experiments.common import SCORED_SPLITS, Experiment, markdown_table, token_scores
from lilo_bringup.experiments.diagnostics import decision_stats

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
    chain, path = {}, None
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
        chain[label] = {s: decision_stats(summaries[s]['results'], defaults[s]) for s in SCORED_SPLITS}
        chain[label]['memory'] = memory_steps.info(path)

    lines = ['## CLS-NR (0-100) on held-out splits', '']
    lines += markdown_table(['planner', *SCORED_SPLITS], [[k, *v.values()] for k, v in rows.items()])
    pdm, evo = rows['PDM-Closed'], rows['LiloDriver (evolved)']
    lines += [
        '',
        '## Targets',
        '',
        f'- evolved ≥ PDM-Closed + 3 on test14-hard: {_delta(evo, pdm, "test14-hard")}',
        f'- evolved not below PDM-Closed on val14: {_delta(evo, pdm, "val14")}',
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
    return exp.finish({'rows': rows, 'chain': chain}, lines, command)


def _delta(a: dict, b: dict, split: str) -> str:
    if a[split] is None or b[split] is None:
        return 'not measured'
    return f'{a[split]:.2f} vs {b[split]:.2f} ({a[split] - b[split]:+.2f})'
