"""Per-scenario result files (written atomically as scenarios finish) and the summary built from them."""

from __future__ import annotations

import json
from pathlib import Path

from lilo_common.atomic import write_text_atomic
from lilo_sim_bridge.metrics import aggregate

SCENARIOS_DIR = 'scenarios'
SUMMARY = 'summary.json'


def write_json_atomic(path: Path, data) -> None:
    write_text_atomic(path, json.dumps(data, indent=1, sort_keys=True))


def scenario_path(out: Path, token: str) -> Path:
    return Path(out) / SCENARIOS_DIR / f'{token}.json'


def load_finished(out: Path, planner: str) -> dict[str, dict]:
    """Results already in OUT for this planner (for --resume); unreadable files are ignored (redone)."""
    done = {}
    folder = Path(out) / SCENARIOS_DIR
    if not folder.is_dir():
        return done
    for p in sorted(folder.glob('*.json')):
        try:
            data = json.loads(p.read_text())
        except (OSError, ValueError):
            continue
        if data.get('planner') == planner and 'token' in data:
            done[data['token']] = data
    return done


def build_summary(planner: str, split: str | None, results: list[dict]) -> dict:
    """summary.json: final_score and per_type on 0–100, failed scenarios by token, every metric value."""
    results = sorted(results, key=lambda r: r['token'])
    ok = [r for r in results if r['status'] == 'ok']
    agg = aggregate((r['scenario_type'], r['score']) for r in ok)
    return {
        'planner': planner,
        'split': split,
        'final_score': round(100.0 * agg['final_score'], 6) if ok else None,
        'per_type': {t: round(100.0 * s, 6) for t, s in agg['per_type'].items()},
        'per_type_count': agg['per_type_count'],
        'num_scenarios': len(ok),
        'num_failed': len(results) - len(ok),
        'failed': {r['token']: r['reason'] for r in results if r['status'] != 'ok'},
        'scenarios': {
            r['token']: {
                'scenario_type': r['scenario_type'],
                'log_name': r['log_name'],
                'score': r.get('score'),
                'metrics': r.get('metrics', {}),
            }
            for r in results
        },
    }
