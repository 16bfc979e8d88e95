#!/usr/bin/env bash
# Start the LiloDriver node graph (sim_bridge, perception, encoder, planner) and drive scenarios to the end.
#
#   scripts/bringup.sh --data DIR --split S --per-type N [--record BAGDIR] [--inprocess | --ros]
#                      [--types T ...] [--max-iterations K] [--checkpoint PT] [--without NODE ...]
#
# With ROS 2 Jazzy sourced (rclpy importable, `ros2` on PATH, the workspace built and sourced) every node
# runs in its own process: `ros2 run <pkg> <exe> --ros-args --params-file <share>/<pkg>/config/<exe>.param.yaml`,
# and --record runs `ros2 bag record -s mcap`. Otherwise (or with --inprocess) the same graph runs in one
# process on the lockstep host (python -m lilo_bringup.graph_runner). Each scenario's score is printed
# as it finishes. Ctrl-C stops every node; a node that exits early is reported by name.
set -uo pipefail
cd "$(dirname "$0")/.."

usage() { sed -n '2,11p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-2}"; }

MODE=auto DATA= SPLIT=val14 PER_TYPE=1 RECORD= MAX_IT=0 CHECKPOINT=
TYPES=() WITHOUT=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --data) DATA=$2; shift 2 ;;
    --split) SPLIT=$2; shift 2 ;;
    --per-type) PER_TYPE=$2; shift 2 ;;
    --record) RECORD=$2; shift 2 ;;
    --max-iterations) MAX_IT=$2; shift 2 ;;
    --checkpoint) CHECKPOINT=$2; shift 2 ;;
    --inprocess) MODE=inprocess; shift ;;
    --ros) MODE=ros; shift ;;
    --types) shift; while [[ $# -gt 0 && $1 != --* ]]; do TYPES+=("$1"); shift; done ;;
    --without) shift; while [[ $# -gt 0 && $1 != --* ]]; do WITHOUT+=("$1"); shift; done ;;
    -h|--help) usage 0 ;;
    *) echo "bringup: unknown option $1" >&2; usage 2 ;;
  esac
done
[[ -n $DATA ]] || { echo "bringup: --data DIR is required" >&2; usage 2; }

PY=python3
[[ -x .venv/bin/python ]] && PY=.venv/bin/python
if [[ $MODE == auto ]]; then
  if command -v ros2 >/dev/null 2>&1 && python3 -c 'import rclpy' >/dev/null 2>&1; then MODE=ros; else MODE=inprocess; fi
fi

if [[ $MODE == inprocess ]]; then
  args=(--data "$DATA" --split "$SPLIT" --per-type "$PER_TYPE" --max-iterations "$MAX_IT")
  [[ -n $RECORD ]] && args+=(--record "$RECORD")
  [[ -n $CHECKPOINT ]] && args+=(--checkpoint "$CHECKPOINT")
  [[ ${#TYPES[@]} -gt 0 ]] && args+=(--types "${TYPES[@]}")
  [[ ${#WITHOUT[@]} -gt 0 ]] && args+=(--without "${WITHOUT[@]}")
  echo "bringup: lockstep host (one process): sim_bridge + perception + encoder + planner" >&2
  exec "$PY" -m lilo_bringup.graph_runner "${args[@]}"
fi

# --- ROS mode: one process per node --------------------------------------------------------------------
command -v ros2 >/dev/null 2>&1 || { echo "bringup: --ros needs ROS 2 Jazzy sourced (ros2 not on PATH)" >&2; exit 2; }
declare -A PKG=([sim_bridge_node]=lilo_sim_bridge [perception_node]=lilo_perception
                [encoder_node]=lilo_encoder [planner_node]=lilo_planner)
ORDER=(perception_node encoder_node planner_node sim_bridge_node)
declare -A PIDS=()
# Job control: each node runs in its own process group and keeps the default SIGINT action (background jobs
# of a non-interactive shell would ignore it), so Ctrl-C reaches this script and it stops each group.
set -m
skip() { local n; for n in "${WITHOUT[@]}"; do [[ "${n}_node" == "$1" ]] && return 0; done; return 1; }

stop_all() {
  local name
  for name in "${!PIDS[@]}"; do kill -INT -- "-${PIDS[$name]}" 2>/dev/null; done
  for name in "${!PIDS[@]}"; do wait "${PIDS[$name]}" 2>/dev/null; done
}
trap 'echo "bringup: Ctrl-C, stopping every node" >&2; stop_all; exit 130' INT TERM

# start NAME CMD...: run CMD with its output prefixed by [NAME]. The prefixer ignores SIGINT, so what a node
# prints while it shuts down on Ctrl-C still gets through.
start() {
  local name=$1; shift
  ( "$@" 2>&1 | (trap '' INT; sed -u "s/^/[$name] /") ) &
  PIDS[$name]=$!
}

if [[ -n $RECORD ]]; then
  start rosbag ros2 bag record -s mcap -o "$RECORD" -a --use-sim-time
fi
for exe in "${ORDER[@]}"; do
  skip "$exe" && continue
  pkg=${PKG[$exe]}
  params="$(ros2 pkg prefix "$pkg")/share/$pkg/config/$exe.param.yaml"
  extra=()
  case $exe in
    sim_bridge_node)
      extra=(-p "data_dir:=$DATA" -p "split:=$SPLIT" -p "per_type:=$PER_TYPE" -p "max_iterations:=$MAX_IT")
      [[ ${#TYPES[@]} -gt 0 ]] && extra+=(-p "scenario_types:=$(IFS=,; echo "${TYPES[*]}")") ;;
    encoder_node) [[ -n $CHECKPOINT ]] && extra=(-p "checkpoint:=$CHECKPOINT") ;;
  esac
  start "$exe" ros2 run "$pkg" "$exe" --ros-args --params-file "$params" "${extra[@]}"
done

# sim_bridge finishing ends the run; any other process exiting first is a dead node.
status=0
while true; do
  wait -n "${PIDS[@]}"
  for name in "${!PIDS[@]}"; do
    if ! kill -0 "${PIDS[$name]}" 2>/dev/null; then
      wait "${PIDS[$name]}"; code=$?
      unset "PIDS[$name]"
      if [[ $name == sim_bridge_node && $code -eq 0 ]]; then
        echo "bringup: sim_bridge finished every scenario; stopping the other nodes" >&2
      else
        echo "bringup: node $name died (exit code $code); stopping the other nodes" >&2
        status=1
      fi
      stop_all
      exit $status
    fi
  done
done
