#!/usr/bin/env bash
# `make demo`: LiloDriver itself, end to end, on the embedded default data (8 to 10 minutes on two cores once
# the venv is built).
#
#  1. generate a small long-tail benchmark in nuPlan's formats: `learn14-hard` (what the memory may learn
#     from) and `test14-hard` (scored only), PER_TYPE scenarios of each of the 14 types, unless present;
#  2. build a memory from learn14-hard with the packaged encoder (`lilo memory init/add`) and evolve it
#     (`lilo memory evolve`: DBSCAN clusters, a closed-loop grid search proves a behavior per cluster), then
#     fill every record's outcome vector over the library (`lilo memory outcomes --top all`): the evidence
#     the decisions weigh;
#  3. drive every test14-hard scenario with LiloDriver through the six nodes (sim_bridge -> perception ->
#     encoder -> memory -> reasoner -> planner, lockstep host) with the default LLM (a missing model falls
#     back to the memory vote, and the decisions say so); the simulation waits for the model (--lockstep), so
#     the demo's scores do not depend on how busy the machine is;
#  4. score the expert (log replay) and PDM-Closed (default behavior) on the same scenarios;
#  5. the strongest non-adaptive rivals (`lilo memory library`): every behavior of the library (the grid, then
#     the presets) on every scenario of learn14-hard and test14-hard; best fixed is the one behavior with the
#     best mean on learn14-hard (the demo's learning split), scored on test14-hard; the oracle is each
#     test14-hard scenario's best behavior in hindsight (a ceiling, not a planner). The grid search's
#     simulations are reused from the memory (--cache-from);
#  6. print the five side by side per type, LiloDriver's share of the oracle's headroom over best fixed, its
#     regret, its paired difference from best fixed with a 95 % bootstrap interval and a sign test (a win only
#     where both agree), and the reasoner's decisions with their rationales. Each `lilo eval` writes a markdown
#     report with pictures; LiloDriver's shows every decision beside the drive.
#
# Environment: LILO_DEMO_DATA (data/demo), LILO_DEMO_OUT (out/demo), LILO_DEMO_PER_TYPE (4, 56 a split: the
# size at which three seeds each showed a win beyond the noise, in about ten minutes), LILO_DEMO_SEED (0: the
# generator's base seed; another seed draws other scenarios, into another LILO_DEMO_DATA),
# LILO_DEMO_GRID (small), LILO_DEMO_REASONER (llama_cpp), LILO_DEMO_GRAPH (1: through the six nodes; 0: LiloDriver
# called directly, the same scores), LILO_DEMO_LOCKSTEP (1; 0: the vehicle's 1 s wall-clock deadline, a late
# answer becomes the memory vote).
set -euo pipefail
cd "$(dirname "$0")/.."
LILO=.venv/bin/lilo
DATA=${LILO_DEMO_DATA:-data/demo}
OUT=${LILO_DEMO_OUT:-out/demo}
PER_TYPE=${LILO_DEMO_PER_TYPE:-4}
SEED=${LILO_DEMO_SEED:-0}
GRID=${LILO_DEMO_GRID:-small}
REASONER=${LILO_DEMO_REASONER:-llama_cpp}
GRAPH=$([ "${LILO_DEMO_GRAPH:-1}" = 1 ] && echo --graph || true)
LOCKSTEP=$([ "${LILO_DEMO_LOCKSTEP:-1}" = 1 ] && echo --lockstep || true)
MEMORY=$OUT/memory.db
STAMP="per_type=$PER_TYPE seed=$SEED grid=$GRID data=$DATA"

# A rerun reuses what an earlier one left, so that must be this demo's: a split that holds this draw (its
# generator record, selection.json, says PER_TYPE a type drawn with SEED; `lilo data generate --reuse` refuses
# another draw) and an OUT written with the same settings.
if [ -e "$OUT" ] && [ "$(cat "$OUT/demo.stamp" 2>/dev/null)" != "$STAMP" ] && [ -n "$(ls -A "$OUT")" ]; then
  echo "demo: $OUT holds another demo's results ($(cat "$OUT/demo.stamp" 2>/dev/null || echo 'no demo.stamp'))," \
    "not those of $STAMP; remove it or set LILO_DEMO_OUT to another folder" >&2
  exit 2
fi
mkdir -p "$OUT"
echo "$STAMP" >"$OUT/demo.stamp"

for split in learn14-hard test14-hard; do
  echo "== $split ($PER_TYPE per type, seed $SEED) in $DATA"
  $LILO data generate --split "$split" --per-type "$PER_TYPE" --seed "$SEED" --out "$DATA" --reuse ||
    { echo "demo: set LILO_DEMO_DATA to another folder for this draw" >&2; exit 2; }
done
$LILO data info "$DATA"

echo
echo "== memory from learn14-hard: $MEMORY"
if [ ! -f "$MEMORY" ]; then
  ENCODER=$(.venv/bin/python -c 'from lilo_encoder.checkpoint import default_checkpoint_path as p; print(p())')
  $LILO memory init --encoder "$ENCODER" --out "$MEMORY"
fi
$LILO memory add --memory "$MEMORY" --data "$DATA" --split learn14-hard --workers 2
$LILO memory evolve --memory "$MEMORY" --data "$DATA" --grid "$GRID" --workers 2
# every record's outcome vector over the whole library: the evidence rule anchors at the memory's best fixed
# behavior, and step 5 reads these simulations from the memory's cache instead of running them again
$LILO memory outcomes --memory "$MEMORY" --data "$DATA" --grid "$GRID" --top all --workers 2
$LILO memory info --memory "$MEMORY"

echo
echo "== LiloDriver on test14-hard ${GRAPH:+through the six nodes }(reasoner: $REASONER${LOCKSTEP:+, lockstep})"
run_eval() {  # planner out [options...]
  local planner=$1 out=$2; shift 2
  $LILO eval --planner "$planner" --data "$DATA" --split test14-hard --workers 2 --out "$out" "$@" \
    >"$out.log" 2>&1 || { cat "$out.log"; exit 1; }
}
run_eval lilodriver "$OUT/eval_lilodriver" --memory "$MEMORY" --reasoner "$REASONER" $GRAPH $LOCKSTEP
echo "== the expert and PDM-Closed on the same scenarios"
run_eval log_replay "$OUT/eval_log_replay"
run_eval pdm_closed "$OUT/eval_pdm_closed"
echo "== best fixed (chosen on learn14-hard) and the oracle: every library behavior on every scenario"
$LILO memory library --data "$DATA" --split test14-hard --fixed-from learn14-hard --grid "$GRID" \
  --out "$OUT/library" --cache-from "$MEMORY" --workers 2 >"$OUT/library.log" 2>&1 || { cat "$OUT/library.log"; exit 1; }

.venv/bin/python - "$OUT" <<'PY'
import json, sys
from pathlib import Path
from lilo_sim_bridge.evaluation.results import scenario_dir
out = Path(sys.argv[1])
from lilo_memory.library_runs import stored_scores
from math import comb

from lilo_memory.rivals import SAME, headroom_share, paired_difference
names = {'log_replay': 'expert', 'pdm_closed': 'PDM-Closed', 'lilodriver': 'LiloDriver'}
runs = {n: json.loads((out / f'eval_{p}' / 'summary.json').read_text()) for p, n in names.items()}
per_type = {n: dict(r['per_type']) for n, r in runs.items()}
total = {n: r['final_score'] for n, r in runs.items()}
rivals = json.loads((out / 'library' / 'table-test14-hard.json').read_text())
for key, name in (('best_fixed', 'best fixed'), ('oracle', 'oracle')):
    per_type[name] = {t: row[key] for t, row in rivals['rows'].items() if t != 'total'}
    total[name] = rivals['rows']['total'][key]
types = sorted(per_type['LiloDriver'])
print(f"\n{'test14-hard scenario type':<56}" + ''.join(f'{n:>12}' for n in per_type))
for t in types:
    print(f'{t:<56}' + ''.join(f"{p.get(t, float('nan')):>12.1f}" for p in per_type.values()))
print(f"{'CLS-NR (0-100)':<56}" + ''.join(f'{v:>12.1f}' for v in total.values()))
fixed = rivals['fixed_behavior'].split('@')[0]
share = headroom_share(total['LiloDriver'], total['best fixed'], total['oracle'])
print(f"\nbest fixed: `{fixed}`, the library's best mean on {rivals['chosen_on']} (the memory's split), scored here;"
      " oracle: each scenario's best library behavior in hindsight (a ceiling, not a planner).")
print(f"LiloDriver captures {'-' if share is None else f'{100 * share:.0f} %'} of the oracle's headroom over"
      f" best fixed ({total['oracle'] - total['best fixed']:.1f} points); mean regret (oracle - LiloDriver)"
      f" {total['oracle'] - total['LiloDriver']:.1f}.")
library = stored_scores(out / 'library' / 'test14-hard')
fixed_scores = {t: per[rivals['fixed_behavior']] for t, per in library.items()}
lilo = {t: 100.0 * s['score'] for t, s in runs['LiloDriver']['scenarios'].items()}
diff = paired_difference(lilo, fixed_scores)
# a bootstrap of a few dozen scenes, few of which differ, is too narrow (it never draws a loss it has not seen):
# the verdict also asks the exact sign test over the scenes that differ (two-sided, p < 0.05)
gaps = [lilo[t] - fixed_scores[t] for t in lilo if abs(lilo[t] - fixed_scores[t]) > SAME]
wins = sum(g > 0 for g in gaps)
k, n = min(wins, len(gaps) - wins), len(gaps)
sign_p = min(1.0, 2 * sum(comb(n, i) for i in range(k + 1)) / 2**n) if n else 1.0
if diff['low'] > 0 and sign_p < 0.05:
    verdict = 'a win beyond the scene-to-scene noise'
elif diff['high'] < 0 and sign_p < 0.05:
    verdict = 'a loss beyond the scene-to-scene noise'
else:
    verdict = 'no win either way at this size: read the default-size tables (docs/experiments/results.md)'
print(f"LiloDriver - best fixed on the same {diff['n']} scenes: {diff['mean']:+.1f} points, 95 % bootstrap interval"
      f" [{diff['low']:+.1f}, {diff['high']:+.1f}]; {wins} of the {n} scenes that differ are wins (sign test"
      f" p = {sign_p:.2f}); {verdict}.")
print('\nLiloDriver decisions (scenario type: chosen behavior [backend] - rationale)')
for path in sorted(scenario_dir(out / 'eval_lilodriver', 'lilodriver').glob('*.json')):
    result = json.loads(path.read_text())
    for d in result.get('decisions', []):
        fallback = f" (fallback: {d['fallback_reason'].split(':')[0]})" if d.get('fallback_reason') else ''
        print(f"  {result['scenario_type']:<54} t={d['time_s']:4.1f}s {d['behavior'].split('@')[0]:<14} "
              f"[{d['backend']}] {d['rationale']}{fallback}")
print('\nreports: ' + '  '.join(str(out / f'eval_{p}' / 'report.md') for p in names))
PY
