"""``lilo experiment lifelong``: the paper's Table II, the lifelong protocol of DESIGN.md.

The encoder is the one trained on common types only (lilo_encoder's ``scene_encoder_common.pt``). The
initial memory holds the common types of ``learn14-hard``; it then meets, in order, W, N, C and T (the
rare types of ``learn14-hard``), evolving after each. After every phase LiloDriver is scored on
``test14-hard``, which nothing tunes on: Common (all common types together), W, N, C, T and Total.
Each phase has its own memory file, a copy of the previous one, so its simulation cache serves each later
evolve. Beside the phases: best fixed (one library behavior, chosen on ``train`` + ``learn14-hard``) and the
oracle (each scenario's best behavior in hindsight, not a planner), and each phase's share of the oracle's
headroom over best fixed and its regret (:mod:`lilo_bringup.experiments.rivals`).
"""

from __future__ import annotations

from lilo_bringup.experiments import memory_steps, rivals
from lilo_bringup.experiments.common import (
    RARE_TYPES,
    Experiment,
    common_types,
    group_score,
    markdown_table,
    token_scores,
)
from lilo_bringup.experiments.diagnostics import decision_stats

COMMON_ENCODER = 'scene_encoder_common.pt'
COLUMNS = ('Common', *RARE_TYPES, 'Total')


def common_encoder_path() -> str:
    from importlib import resources

    return str(resources.files('lilo_encoder') / 'checkpoints' / COMMON_ENCODER)


def phase_scores(summary: dict, types: list[str]) -> dict[str, float | None]:
    common = [t for t in common_types() if t in types]
    out = {'Common': group_score(summary, common)}
    out.update({key: group_score(summary, [t]) for key, t in RARE_TYPES.items()})
    out['Total'] = summary['final_score']
    return out


def _columns(per_token: dict[str, float], types_of: dict[str, str], types: list[str]) -> dict[str, float | None]:
    """The phase table's columns (0-100) of per-token scores, as phase_scores gives them for a run."""

    def mean(group) -> float | None:
        values = [v for t, v in per_token.items() if types_of[t] in group]
        return round(sum(values) / len(values), 4) if values else None

    out = {'Common': mean([t for t in common_types() if t in types])}
    out.update({key: mean([t]) for key, t in RARE_TYPES.items()})
    out['Total'] = mean(set(types_of.values()))
    return out


def run(exp: Experiment, command: str) -> dict:
    exp.ensure_splits(('train', 'learn14-hard', 'test14-hard'))
    types = exp.sizes.types or [*common_types(), *RARE_TYPES.values()]
    scored = exp.refs('test14-hard')
    pdm = exp.evaluate('pdm_closed', 'pdm_closed', 'test14-hard', scored)
    steps = [('initial (common)', [t for t in common_types() if t in types])]
    steps += [(f'+ {key}', [t]) for key, t in RARE_TYPES.items() if t in types]
    phases, chosen, chain, path = [], [], {}, None
    for i, (name, add_types) in enumerate(steps):
        path = memory_steps.phase(exp, exp.out / f'memory_lifelong_{i}.db', path, common_encoder_path())
        options = exp.lilodriver_options(path)
        added = memory_steps.add(exp, path, 'learn14-hard', add_types)
        memory_steps.evolve(exp, path)
        # each phase is its own evaluation folder: the memory changed, so nothing may be resumed across phases
        summary = exp.evaluate(f'lifelong_phase{i}', 'lilodriver', 'test14-hard', scored, options)
        phases.append({'name': name, 'added': added, **phase_scores(summary, types)})
        chosen.append(rivals.percent(token_scores(summary)))
        chain[name] = decision_stats(summary['results'], token_scores(pdm))
        chain[name]['memory'] = memory_steps.info(path)
    baseline = {'name': 'PDM-Closed', **phase_scores(pdm, types)}
    choice = rivals.choose(exp)
    table, library = rivals.table(exp, choice, 'test14-hard', scored)
    types_of = {r.token: r.scenario_type for r in scored}
    references = [
        {'name': f'best fixed (`{choice.name}`, chosen on train + learn14-hard)'}
        | _columns({t: v[choice.fixed] for t, v in library.items()}, types_of, types),
        {'name': 'oracle (per-scenario best in hindsight; not a planner)'}
        | _columns({t: max(v.values()) for t, v in library.items()}, types_of, types),
    ]
    for p, phase_chosen in zip(phases, chosen, strict=True):
        versus = rivals.versus(phase_chosen, table, library, types_of)
        p['headroom_share'], p['regret'] = versus['headroom_share'], versus['regret'].get('total')
        p['vs_best_fixed'] = versus['vs_best_fixed']

    lines = ['## CLS-NR (0-100) on test14-hard after each phase', '']
    lines += markdown_table(['phase', *COLUMNS], [[p['name'], *(p[c] for c in COLUMNS)] for p in phases])
    lines += markdown_table(['baseline', *COLUMNS], [[baseline['name'], *(baseline[c] for c in COLUMNS)]])[2:]
    lines += markdown_table(['rival', *COLUMNS], [[r['name'], *(r[c] for c in COLUMNS)] for r in references])[2:]
    lines += [
        '',
        'Each phase against best fixed: the paired difference on the same scenarios with its 95 % bootstrap '
        "interval, the share of the oracle's headroom it captures, its mean regret.",
        '',
    ]
    lines += markdown_table(
        ['phase', '− best fixed [95 % CI]', 'headroom share', 'regret (oracle − LiloDriver)'],
        [
            [p['name'], rivals.difference_text(p['vs_best_fixed']), rivals.share_text(p['headroom_share']), p['regret']]
            for p in phases
        ],
    )
    lines += ['', f'![per-type scores by phase]({_figure(exp, phases, baseline)})', '', '## Targets', '']
    lines += _targets(phases)
    lines += ['', '## The chain, phase by phase', '']
    for name, stats in chain.items():
        mem = stats['memory']
        proven = sum(1 for c in mem.get('clusters', []) if c.get('proven_behavior'))
        lines.append(
            f'- {name}: {mem.get("records")} records, {len(mem.get("clusters", []))} clusters '
            f'({proven} proven); {stats["summary"]}'
        )
    payload = {
        'phases': phases,
        'baseline': baseline,
        'references': references,
        'rivals': table.to_dict(),
        'chain': chain,
    }
    return exp.finish(payload, lines, command)


def _targets(phases: list[dict]) -> list[str]:
    first = phases[0]
    out = []
    for i, p in enumerate(phases[1:], start=1):
        key = p['name'].removeprefix('+ ')
        before, after = phases[i - 1].get(key), p.get(key)
        if before is not None and after is not None:
            ok = 'met' if after - before >= 3.0 else 'missed'
            out.append(f'- {key} gains ≥ 3 in its phase: {before:.2f} → {after:.2f} ({after - before:+.2f}, {ok})')
    if first['Common'] is not None:
        drift = max(abs(p['Common'] - first['Common']) for p in phases if p['Common'] is not None)
        out.append(f'- Common within ±0.5 of its initial {first["Common"]:.2f}: largest drift {drift:.2f}')
    return out


def _figure(exp: Experiment, phases: list[dict], baseline: dict) -> str:
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.5))
    x = range(len(phases))
    for col in COLUMNS:
        ys = [p[col] if p[col] is not None else float('nan') for p in phases]
        ax.plot(x, ys, marker='o', lw=2.5 if col == 'Total' else 1.2, label=col)
    if baseline['Total'] is not None:
        ax.axhline(baseline['Total'], color='0.5', ls='--', lw=1, label='PDM-Closed total')
    ax.set_xticks(list(x), [p['name'] for p in phases])
    ax.set_ylabel('CLS-NR on test14-hard')
    ax.set_ylim(0, 100)
    ax.legend(fontsize=7, ncol=4, loc='lower right')
    name = exp.save_figure(fig, 'lifelong_phases.png')
    plt.close(fig)
    return name
