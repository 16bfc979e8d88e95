#!/usr/bin/env bash
# Re-record the rosbag-replay regression bags in tests/bags/ and their memory after an intended behavior
# change of a node (planner, perception, encoder, memory, reasoner). Generates into a temp folder the val14
# scenarios the bags replay (the tests' small_dataset fixture: 1 per type, seed 0) and the train scenarios
# the memory learns from, builds and evolves the memory, runs the six-node graph on the scenarios listed in
# lilo_bringup/regression_bags.py and replaces tests/bags/memory.db and the bags. A few minutes on 2 cores.
# Review `git diff --stat tests/bags` and commit.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
"$PY" - <<'PYEOF'
import tempfile
from lilo_bringup.regression_bags import generate_inputs, record_regression_bags

with tempfile.TemporaryDirectory() as data:
    generate_inputs(data)
    for path in record_regression_bags(data):
        size = sum(f.stat().st_size for f in path.iterdir()) if path.is_dir() else path.stat().st_size
        print(f'{path}  {size / 1e6:.2f} MB')
PYEOF
