"""``lilo experiment ablation``: the paper's Table IV, each component removed in turn, on ``val14`` and
``test14-hard``.

- full: the evolved memory (``train`` + ``learn14-hard``) and the chosen reasoner backend;
- without LLM: the same memory, the ``memory_vote`` backend (the retrieved neighbours' vote or the cluster's
  proven behavior);
- without memory: the LLM with the presets only, no few-shot examples and no proven behaviors (an empty
  retrieval, :data:`lilo_bringup.lilodriver.factory.NO_MEMORY`);
- without the scene encoder: a memory of the same records, evolved the same way, but keyed by the hand-made
  scene-statistics vector (lilo_bringup.lilodriver.statistics) instead of the learned embedding.

Beside them, PDM-Closed, best fixed (chosen on the learning splits) and the oracle (hindsight, not a
planner), with each variant's share of the oracle's headroom over best fixed
(:mod:`lilo_bringup.experiments.rivals`).
"""

from __future__ import annotations

from lilo_bringup.experiments import memory_steps, rivals
from lilo_bringup.experiments.common import SCORED_SPLITS, Experiment, markdown_table, token_scores
from lilo_bringup.experiments.diagnostics import decision_stats
from lilo_bringup.lilodriver.factory import NO_MEMORY
from lilo_bringup.lilodriver.statistics import build_statistics_memory
from lilo_memory.rivals import paired_difference


def _memory(exp: Experiment, name: str, encoder: str | None) -> str:
    path = memory_steps.init(exp, exp.out / f'memory_{name}.db', encoder)
    for split in ('train', 'learn14-hard'):
        memory_steps.add(exp, path, split)
    memory_steps.evolve(exp, path)
    return str(path)


def run(exp: Experiment, command: str) -> dict:
    exp.ensure_splits(('train', 'learn14-hard', *SCORED_SPLITS))
    scored = {split: exp.refs(split) for split in SCORED_SPLITS}
    full = _memory(exp, 'full', None)
    splits = {split: exp.learned(split, exp.refs(split)) for split in ('train', 'learn14-hard')}
    stats_path = exp.out / 'memory_statistics.db'
    others = tuple(memory_steps.other_memories(exp, stats_path))
    stats = build_statistics_memory(stats_path, exp.data, splits, exp.workers or 1, others)
    memory_steps.evolve(exp, stats)
    variants = {
        'full': exp.lilodriver_options(full),
        'without LLM (memory_vote)': exp.lilodriver_options(full, reasoner='memory_vote'),
        'without memory (presets only)': exp.lilodriver_options(NO_MEMORY),
        'without scene encoder (statistics)': exp.lilodriver_options(stats),
    }
    pdm = {s: exp.evaluate('pdm_closed', 'pdm_closed', s, refs) for s, refs in scored.items()}
    rows, chain, chosen = {}, {}, {}
    for i, (label, options) in enumerate(variants.items()):
        rows[label], chain[label], chosen[label] = {}, {}, {}
        for s, refs in scored.items():
            summary = exp.evaluate(f'ablation{i}', 'lilodriver', s, refs, options)
            rows[label][s] = summary['final_score']
            chain[label][s] = decision_stats(summary['results'], token_scores(pdm[s]))
            chosen[label][s] = rivals.percent(token_scores(summary))
    # the rivals after the variants: the library of a scored split takes the drives they made
    choice = rivals.choose(exp)
    tables, library = {}, {}
    for s, refs in scored.items():
        tables[s], library[s] = rivals.table(exp, choice, s, refs)
    types = {r.token: r.scenario_type for refs in scored.values() for r in refs}
    against = {
        label: {s: rivals.versus(chosen[label][s], tables[s], library[s], types) for s in scored} for label in variants
    }
    full_row = rows['full']
    # each component's cost, paired on the same scenes: full minus the variant, with its bootstrap interval
    costs = {
        label: {s: paired_difference(chosen['full'][s], chosen[label][s]) if chosen[label][s] else None for s in scored}
        for label in variants
        if label != 'full'
    }

    def cost(row: dict, s: str):
        return (full_row[s] - row[s]) if None not in (row[s], full_row[s]) else None

    references = {
        'PDM-Closed (default behavior)': {s: pdm[s]['final_score'] for s in SCORED_SPLITS},
        f'best fixed (`{choice.name}`, chosen on train + learn14-hard)': {
            s: tables[s].rows['total'].best_fixed for s in SCORED_SPLITS
        },
        'oracle (per-scenario best in hindsight; not a planner)': {
            s: tables[s].rows['total'].oracle for s in SCORED_SPLITS
        },
    }
    lines = ['## CLS-NR (0-100) on the held-out splits', '']
    lines += markdown_table(
        [
            'variant',
            *SCORED_SPLITS,
            *(f'{s} cost vs full [95 % CI]' for s in SCORED_SPLITS),
            *(f'{s} − best fixed [95 % CI]' for s in SCORED_SPLITS),
            *(f'{s} headroom share' for s in SCORED_SPLITS),
            'decisions (test14-hard)',
        ],
        [
            [
                k,
                *(v[s] for s in SCORED_SPLITS),
                *(rivals.difference_text(costs[k][s]) if k in costs else '' for s in SCORED_SPLITS),
                *(rivals.difference_text(against[k][s]['vs_best_fixed']) for s in SCORED_SPLITS),
                *(rivals.share_text(against[k][s]['headroom_share']) for s in SCORED_SPLITS),
                chain[k]['test14-hard']['summary'],
            ]
            for k, v in rows.items()
        ]
        + [
            [k, *(v[s] for s in SCORED_SPLITS), *(cost(v, s) for s in SCORED_SPLITS), '', '', '', '', '']
            for k, v in references.items()
        ],
    )
    lines += [
        '',
        'Target: removing any one component costs ≥ 1 point. Cost: full − the variant, paired on the same '
        'scenarios; − best fixed: the variant − best fixed, paired the same way; each with its 95 % bootstrap '
        'interval. Headroom share: (variant − best fixed) / (oracle − best fixed).',
    ]
    payload = {
        'rows': rows,
        'pdm_closed': references['PDM-Closed (default behavior)'],
        'references': references,
        'chain': chain,
        'rivals': {s: tables[s].to_dict() for s in SCORED_SPLITS},
        'against_rivals': against,
        'costs': costs,
    }
    return exp.finish(payload, lines, command)
