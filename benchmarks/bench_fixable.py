"""Per scenario type: how many scenarios of a split some behavior of the documented grid fixes.

`lilo bench fixable --data D --split learn14-hard [--workers W] [--out DIR]` runs PDM-Closed at its default
and at every preset of ``lilo_planner/presets.yaml`` (the grid: lateral offsets, min gap, max accel/decel,
TTC brake threshold, headway, target speed scale) on every scenario of the split. A scenario counts as
*fine* when the default scores >= 90, *fixed* when the default scores below 90 and some preset >= 90, and
*unfixed* when every behavior scores below 90. The last line is one JSON object {type: {fine, fixed,
unfixed, n}} plus the totals. A report for the memory's headroom; nothing is tuned on it.
"""

from __future__ import annotations

import argparse
import json
import os
from collections import defaultdict
from pathlib import Path

from lilo_common.dataset import load_split, maps_root
from lilo_planner.behavior import load_presets
from lilo_sim_bridge.evaluation.runner import evaluate

PASS = 0.9


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog='lilo bench fixable', description=__doc__.splitlines()[0])
    parser.add_argument('--data', required=True, type=Path)
    parser.add_argument('--split', default='learn14-hard')
    parser.add_argument('--workers', type=int, default=min(2, os.cpu_count() or 1))
    parser.add_argument('--out', type=Path, default=None, help='keep each behavior run under OUT/<planner>')
    args = parser.parse_args(argv)
    refs = load_split(args.data, args.split)
    planners = ['pdm_closed'] + [f'pdm_closed:{name}' for name in load_presets() if name != 'default']
    scores: dict[str, dict[str, float]] = defaultdict(dict)  # token -> planner -> score
    types = {r.token: r.scenario_type for r in refs}
    for planner in planners:
        out = None if args.out is None else args.out / planner.replace(':', '_')
        summary = evaluate(planner, refs, maps_root(args.data), workers=args.workers, out=out, progress=True)
        for token, r in summary['scenarios'].items():
            scores[token][planner] = r['score'] if r['score'] is not None else 0.0
    table: dict[str, dict[str, int]] = {}
    for token, per in sorted(scores.items()):
        row = table.setdefault(types[token], {'fine': 0, 'fixed': 0, 'unfixed': 0, 'n': 0})
        row['n'] += 1
        if per['pdm_closed'] >= PASS:
            row['fine'] += 1
        elif max(per.values()) >= PASS:
            row['fixed'] += 1
        else:
            row['unfixed'] += 1
    print(f'{"type":56s} {"n":>3s} {"fine":>5s} {"fixed":>6s} {"unfixed":>8s}')
    for name, row in sorted(table.items()):
        print(f'{name:56s} {row["n"]:3d} {row["fine"]:5d} {row["fixed"]:6d} {row["unfixed"]:8d}')
    total = {k: sum(r[k] for r in table.values()) for k in ('fine', 'fixed', 'unfixed', 'n')}
    print(json.dumps({'split': args.split, 'grid': planners, 'per_type': table, 'total': total}, sort_keys=True))
    return 0
