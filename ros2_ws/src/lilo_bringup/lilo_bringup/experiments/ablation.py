"""``lilo experiment ablation``: the paper's Table IV, each component removed in turn, on ``test14-hard``.

- full: the evolved memory (``train`` + ``learn14-hard``) and the chosen reasoner backend;
- without LLM: the same memory, the ``memory_vote`` backend (the retrieved neighbours' vote or the cluster's
  proven behavior);
- without memory: the LLM with the presets only, no few-shot examples and no proven behaviors (an empty
  retrieval, :data:`lilo_bringup.lilodriver.factory.NO_MEMORY`);
- without the scene encoder: a memory of the same records, evolved the same way, but keyed by the hand-made
  scene-statistics vector (lilo_bringup.lilodriver.statistics) instead of the learned embedding.
"""

from __future__ import annotations

from lilo_bringup.experiments import memory_steps
from lilo_bringup.experiments.common import Experiment, markdown_table, token_scores
from lilo_bringup.experiments.diagnostics import decision_stats
from lilo_bringup.lilodriver.factory import NO_MEMORY
from lilo_bringup.lilodriver.statistics import build_statistics_memory


def _memory(exp: Experiment, name: str, encoder: str | None) -> str:
    path = memory_steps.init(exp, exp.out / f'memory_{name}.db', encoder)
    for split in ('train', 'learn14-hard'):
        memory_steps.add(exp, path, split)
    memory_steps.evolve(exp, path)
    return str(path)


def run(exp: Experiment, command: str) -> dict:
    exp.ensure_splits(('train', 'learn14-hard', 'test14-hard'))
    scored = exp.refs('test14-hard')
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
    pdm_summary = exp.evaluate('pdm_closed', 'pdm_closed', 'test14-hard', scored)
    rows, chain = {}, {}
    for i, (label, options) in enumerate(variants.items()):
        summary = exp.evaluate(f'ablation{i}', 'lilodriver', 'test14-hard', scored, options)
        rows[label] = summary['final_score']
        chain[label] = decision_stats(summary['results'], token_scores(pdm_summary))
    pdm = pdm_summary['final_score']
    full_score = rows['full']
    lines = ['## CLS-NR (0-100) on test14-hard', '']
    lines += markdown_table(
        ['variant', 'score', 'cost vs full', 'decisions'],
        [
            [k, v, (full_score - v) if None not in (v, full_score) else None, chain[k]['summary']]
            for k, v in rows.items()
        ]
        + [['PDM-Closed (default behavior)', pdm, (full_score - pdm) if None not in (pdm, full_score) else None, '']],
    )
    lines += ['', 'Target: removing any one component costs ≥ 1 point.']
    return exp.finish({'rows': rows, 'pdm_closed': pdm, 'chain': chain}, lines, command)
