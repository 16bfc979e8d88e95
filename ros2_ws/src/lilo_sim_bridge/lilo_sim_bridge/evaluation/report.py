"""OUT/report.md: the per-type table, a bar chart of the type scores and the worst scenarios drawn with the
expert's and the planner's paths (PNG, matplotlib Agg); for a planner that reasons (LiloDriver), each
scenario's decisions beside the picture of its drive."""

from __future__ import annotations

import importlib
from pathlib import Path

import numpy as np

from lilo_common.atomic import atomic_path, write_text_atomic
from lilo_sim_bridge.evaluation.results import to_percent
from lilo_sim_bridge.metrics import METRIC_NAMES

SHORT = {
    'no_ego_at_fault_collisions': 'collisions',
    'drivable_area_compliance': 'drivable',
    'ego_is_making_progress': 'making progress',
    'driving_direction_compliance': 'direction',
    'ego_progress_along_expert_route': 'progress',
    'time_to_collision_within_bound': 'TTC',
    'speed_limit_compliance': 'speed limit',
    'ego_is_comfortable': 'comfort',
}


def _plt():
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, bbox_inches='tight')


def type_chart(summary: dict, path: Path) -> None:
    plt = _plt()
    types = list(summary['per_type'])
    fig, ax = plt.subplots(figsize=(8, 0.35 * len(types) + 1.2))
    vals = [summary['per_type'][t] for t in types]
    ax.barh(types, vals, color='tab:blue')
    for y, v in enumerate(vals):
        ax.text(min(v + 1, 92), y, f'{v:.1f}', va='center', fontsize=8)
    ax.set_xlim(0, 100)
    ax.invert_yaxis()
    ax.set_xlabel('CLS-NR score (0-100)')
    ax.set_title(f'{summary["planner"]} on {summary.get("split") or "?"}: {summary["final_score"] or 0:.2f}')
    _save(fig, path)
    plt.close(fig)


def _generator_renderer():
    """The scene renderer of lilo_scenarios, which a vehicle install does not carry (then: paths only)."""
    try:
        return importlib.import_module('lilo_scenarios.render').render_scenario
    except ImportError:
        return None


def draw_paths(result: dict, path: Path, maps_root=None, db_path=None) -> None:
    """The expert's and the planner's paths; on the generator's scenario picture when it can draw one."""
    ego = np.asarray(result['ego_path'], dtype=float)
    render = _generator_renderer()
    if render is not None and maps_root is not None and db_path is not None:
        try:
            from lilo_common.nuplan_db.scenario_builder import ScenarioRef, load_scenario

            ref = ScenarioRef(db_path, result['token'], result['scenario_type'], result['log_name'], result['map_name'])
            render(load_scenario(ref, maps_root), path, planner_path=ego)
            return
        except Exception:
            pass
    plt = _plt()
    expert = np.asarray(result['expert_path'], dtype=float)
    fig, ax = plt.subplots(figsize=(6, 6))
    if maps_root is not None:
        try:
            from lilo_common.maps.map_api import get_map_api

            api = get_map_api(maps_root, result['map_name'])
            lo, hi = np.minimum(expert.min(0), ego.min(0)) - 30, np.maximum(expert.max(0), ego.max(0)) + 30
            for e in list(api.lanes.values()) + list(api.lane_connectors.values()):
                x0, y0, x1, y1 = e.polygon.bounds
                if x1 >= lo[0] and x0 <= hi[0] and y1 >= lo[1] and y0 <= hi[1]:
                    xs, ys = e.polygon.exterior.xy
                    ax.fill(xs, ys, color='0.9', ec='0.7', lw=0.4)
        except Exception:
            pass
    ax.plot(expert[:, 0], expert[:, 1], '-', color='tab:green', lw=2, label='expert (log)')
    ax.plot(ego[:, 0], ego[:, 1], '--', color='tab:red', lw=2, label=result['planner'])
    ax.plot(*expert[0], 'ko', ms=4)
    ax.set_aspect('equal')
    ax.legend(loc='best', fontsize=8)
    ax.set_title(f'{result["scenario_type"]} {result["token"]}  score {to_percent(result["score"]):.1f}', fontsize=9)
    _save(fig, path)
    plt.close(fig)


def _cell(text: str) -> str:
    return ' '.join(str(text).split()).replace('|', '/')


def decision_lines(result: dict) -> list[str]:
    """A table of one scenario's decisions: when, what was retrieved, the candidates, the choice and why."""
    lines = [
        '| t [s] | cluster | nearest (type, distance, best) | candidates | chosen | backend | ms | rationale |',
        '|---|---|---|---|---|---|---|---|',
    ]
    for d in result['decisions']:
        near = '; '.join(
            f'{n["scenario_type"]} {n["distance"]:.3f} {n["best_behavior"].split("@")[0]}' for n in d['neighbours'][:3]
        )
        cands = ', '.join(c.split('@')[0] for c in d['candidates'])
        why = d['rationale'] + (f' (fallback: {d["fallback_reason"]})' if d.get('fallback_reason') else '')
        ms = sum(d['latency_ms'].values())
        lines.append(
            f'| {d["time_s"]:.1f} | {d["cluster_id"]} | {_cell(near)} | {_cell(cands)} | '
            f'{d["behavior"].split("@")[0]} | {d["backend"]} | {ms:.0f} | {_cell(why)} |'
        )
    return lines


def write_report(
    out: Path,
    summary: dict,
    results: list[dict],
    maps_root=None,
    db_paths: dict | None = None,
    worst: int = 3,
    decision_pictures: int = 6,
) -> Path:
    """``decision_pictures``: how many scenarios with decisions get a picture beside their decision table."""
    out = Path(out)
    (out / 'figures').mkdir(parents=True, exist_ok=True)
    lines = [f'# CLS-NR evaluation: {summary["planner"]} on {summary.get("split") or "?"}', '']
    final = summary['final_score']
    lines += [
        f'Final score: **{final:.2f}** / 100 over {summary["num_scenarios"]} scenarios'
        if final is not None
        else 'No scenario finished.',
        f'(failed: {summary["num_failed"]}).',
        '',
    ]
    ok = [r for r in results if r['status'] == 'ok']
    if ok:
        type_chart(summary, out / 'figures' / 'per_type.png')
        lines += ['![per-type scores](figures/per_type.png)', '']
        header = ['type', 'n', 'score'] + [SHORT[m] for m in METRIC_NAMES]
        lines += ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)]
        for t, score in summary['per_type'].items():
            rows = [r for r in ok if r['scenario_type'] == t]
            means = [np.mean([r['metrics'][m] for r in rows]) for m in METRIC_NAMES]
            lines.append(f'| {t} | {len(rows)} | {score:.1f} | ' + ' | '.join(f'{v:.2f}' for v in means) + ' |')
        lines += ['', 'Metric columns are per-type means in [0, 1]; the score is 0–100.', '']
        lines += ['## Worst scenarios', '']
        for r in sorted(ok, key=lambda r: (r['score'], r['token']))[:worst]:
            name = f'worst_{r["token"]}.png'
            draw_paths(r, out / 'figures' / name, maps_root, (db_paths or {}).get(r['token']))
            bad = ', '.join(f'{SHORT[m]} {r["metrics"][m]:.2f}' for m in METRIC_NAMES if r['metrics'][m] < 1.0)
            lines += [
                f'- `{r["token"]}` ({r["scenario_type"]}): {to_percent(r["score"]):.1f} — {bad or "all 1"}',
                '',
                f'  ![{r["token"]}](figures/{name})',
                '',
            ]
    reasoned = sorted((r for r in ok if r.get('decisions')), key=lambda r: (r['scenario_type'], r['token']))
    if reasoned:
        lines += ['## Decisions', '']
        for i, r in enumerate(reasoned):
            lines += [f'### `{r["token"]}` ({r["scenario_type"]}): {100 * r["score"]:.1f}', '']
            if i < decision_pictures:
                name = f'drive_{r["token"]}.png'
                draw_paths(r, out / 'figures' / name, maps_root, (db_paths or {}).get(r['token']))
                lines += [f'![{r["token"]}](figures/{name})', '']
            lines += decision_lines(r) + ['']
    if summary['failed']:
        lines += ['## Failed scenarios', ''] + [f'- `{t}`: {why}' for t, why in summary['failed'].items()] + ['']
    return write_text_atomic(out / 'report.md', '\n'.join(lines))
