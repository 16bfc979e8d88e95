#!/usr/bin/env bash
# `make demo`: LiloDriver's main job on the embedded default data.
#
#  1. generate the default benchmark (val14, PER_TYPE scenarios of each of the 14 nuPlan types) in nuPlan's
#     formats, unless it is already there;
#  2. drive every scenario closed-loop through the node graph (sim_bridge -> perception -> encoder ->
#     planner -> sim_bridge) on the lockstep host and print their scores (add `--record BAGDIR` to the
#     bringup line to keep every topic in an MCAP rosbag: about 15 MB per scenario, mostly scene tensors);
#  3. score the expert (log replay), nuPlan's IDM baseline and PDM-Closed on the same scenarios with
#     `lilo eval` and print the CLS-NR table; each run writes a markdown report with pictures.
#
# Environment: LILO_DEMO_DATA (data/demo), LILO_DEMO_OUT (out/demo), LILO_DEMO_PER_TYPE (2).
set -euo pipefail
cd "$(dirname "$0")/.."
LILO=.venv/bin/lilo
DATA=${LILO_DEMO_DATA:-data/demo}
OUT=${LILO_DEMO_OUT:-out/demo}
PER_TYPE=${LILO_DEMO_PER_TYPE:-2}

if ! $LILO data info "$DATA" --json 2>/dev/null | tail -1 | grep -q '"val14"'; then
  echo "== generating the default benchmark into $DATA"
  $LILO data generate --split val14 --per-type "$PER_TYPE" --out "$DATA"
fi
$LILO data info "$DATA"

echo
echo "== closed loop through the node graph (lockstep host)"
mkdir -p "$OUT"
scripts/bringup.sh --inprocess --data "$DATA" --split val14 --per-type "$PER_TYPE"

echo
echo "== CLS-NR of the baselines and PDM-Closed on the same scenarios"
for planner in log_replay idm pdm_closed; do
  $LILO eval --planner "$planner" --data "$DATA" --split val14 --per-type "$PER_TYPE" --workers 2 \
    --out "$OUT/eval_$planner" >"$OUT/eval_$planner.log" 2>&1 || { cat "$OUT/eval_$planner.log"; exit 1; }
done
.venv/bin/python - "$OUT" <<'PY'
import json, sys
from pathlib import Path
out = Path(sys.argv[1])
runs = {p: json.loads((out / f'eval_{p}' / 'summary.json').read_text()) for p in ('log_replay', 'idm', 'pdm_closed')}
types = sorted(next(iter(runs.values()))['per_type'])
print(f"{'scenario type':<56}" + ''.join(f'{p:>12}' for p in runs))
for t in types:
    print(f'{t:<56}' + ''.join(f"{r['per_type'][t]:>12.1f}" for r in runs.values()))
print(f"{'CLS-NR (0-100)':<56}" + ''.join(f"{r['final_score']:>12.1f}" for r in runs.values()))
print('\nreports: ' + '  '.join(str(out / f'eval_{p}' / 'report.md') for p in runs))
PY
