#!/usr/bin/env bash
# Re-record the rosbag-replay regression bags in tests/bags/ after an intended behavior change of the
# planner, perception or encoder nodes. Generates the same data as the tests' small_dataset fixture
# (val14, 1 scenario per type, seed 0) into a temp folder, runs the graph on the scenarios listed in
# lilo_bringup/regression_bags.py and replaces the bags. Review `git diff --stat tests/bags` and commit.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PY:-.venv/bin/python}
"$PY" - <<'PYEOF'
import tempfile
from lilo_scenarios.generate import generate_split
from lilo_bringup.regression_bags import SPLIT, record_regression_bags

with tempfile.TemporaryDirectory() as data:
    generate_split(SPLIT, data, per_type=1, seed=0, workers=1)
    for bag in record_regression_bags(data):
        size = sum(f.stat().st_size for f in bag.iterdir())
        print(f'{bag}  {size / 1e6:.2f} MB')
PYEOF
