#!/usr/bin/env bash
# The busy-machine check: run tests beside two busy loops, as on a developer's machine that does other work.
#
#   scripts/busy_check.sh               the reasoner, host and graph tests
#   scripts/busy_check.sh all           the whole suite
#   scripts/busy_check.sh PYTEST_ARGS   any pytest arguments; without a path, the default tests with them
#   PYTHON=/path/to/python ...          another interpreter than .venv/bin/python
#
# Run it before a change to the reasoner or the node hosts lands: a test that passes only on a quiet machine
# tests the machine, not the behavior it names (issue 25). The two loops use both cores of a 2-core machine
# fully; each one exits when this script is gone, even after a SIGKILL, so nothing keeps spinning. Prints the
# wall time and the load at the end; exits with pytest's status.
set -u
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}  # PYTHON: another interpreter (a shared venv)
[[ -x $PY ]] || PY=python3

loops=()
stop_loops() { local p; for p in "${loops[@]}"; do kill "$p" 2>/dev/null; done; }
trap stop_loops EXIT
trap 'exit 130' INT TERM HUP
for _ in 1 2; do
  # busy until its parent (this script) is gone
  python3 -c 'import os
parent = os.getppid()
while os.getppid() == parent:
    pass' &
  loops+=($!)
done

DEFAULT=(ros2_ws/src/lilo_reasoner/test tests/test_graph_runtime.py tests/test_graph_rclpy_params.py
  tests/test_graph_rclpy_rule.py tests/test_graph_six_nodes.py tests/test_graph_faults.py
  tests/test_graph_handshake.py ros2_ws/src/lilo_bringup/test/test_lilodriver_graph.py)
if [[ ${1:-} == all ]]; then
  shift  # pytest.ini's testpaths: every test
else
  paths=0
  for a in "$@"; do [[ $a != -* && -e ${a%%::*} ]] && paths=1; done
  ((paths)) || set -- "${DEFAULT[@]}" "$@"
fi
start=$SECONDS
"$PY" -m pytest "$@"
rc=$?
echo "busy_check: pytest exit $rc after $((SECONDS - start)) s beside two busy loops" \
  "(load $(cut -d' ' -f1-3 /proc/loadavg 2>/dev/null || echo unknown))" >&2
exit $rc
