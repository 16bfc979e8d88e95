#!/usr/bin/env bash
# Start the LiloDriver node graph (sim_bridge + the nodes of lilo_bringup/nodes.py) and drive scenarios to the end.
#
#   scripts/bringup.sh --data DIR --split S --per-type N [--record BAGDIR [--record-tensors]] [--inprocess | --ros]
#                      [--types T ...] [--max-iterations K] [--checkpoint PT] [--without NODE ...] [--viz]
#                      [--memory M [--reasoner B] [--model GGUF] [--lockstep]]
#
# Without --memory the planner drives its configured behavior (PDM-Closed); with a memory (`lilo memory init`)
# the memory and reasoner nodes join and the graph is LiloDriver. --lockstep: the simulation waits for the model
# (the reasoner's answer, and the planner for each decision before the next frame), as `lilo eval --lockstep`
# and the lockstep host do, so a DDS run gives the lockstep host's scores on a loaded machine too.
#
# Where rclpy is importable (the pip route's .venv, or ROS 2 Jazzy and the workspace sourced) every node runs
# in its own process: its installed executable (install/<pkg>/lib/<pkg>/<exe> of a colcon install, found as
# `ros2 run` finds it, or the venv's console script; `python -m <module>` where none is installed) with
# `--ros-args --params-file <config>/<exe>.param.yaml`; --record starts the recorder node (every topic over
# the middleware into an MCAP rosbag2 on the sim-time timeline) and sim_bridge waits for its subscriptions.
# Otherwise (or with --inprocess) the same graph runs in one process on the lockstep host. Each scenario's
# score is printed as it finishes. Ctrl-C (or SIGTERM, or a hang-up) stops every node (SIGINT, then SIGTERM,
# then SIGKILL after a grace period); a node that exits early is reported by name, and a run that fails (the
# graph never ready, results not acknowledged, a dead node) exits non-zero.
set -uo pipefail
# Started with SIGINT ignored (`nohup scripts/bringup.sh ... &` from a script, where background jobs ignore it),
# bash can trap neither it nor restore it, and every node would inherit it: Ctrl-C and the SIGINT shutdown path
# (the recorder closing its bag) would do nothing. Start again with the default action.
if [[ $(trap -p INT) == "trap -- '' SIGINT" && -z ${LILO_BRINGUP_SIGINT_RESTORED:-} ]]; then
  LILO_BRINGUP_SIGINT_RESTORED=1 exec env --default-signal=INT bash "$0" "$@"
fi
cd "$(dirname "$0")/.."

usage() { sed -n '2,21p' "$0" | sed 's/^# \{0,1\}//'; exit "${1:-2}"; }

MODE=auto DATA= SPLIT=val14 PER_TYPE=1 RECORD= MAX_IT=0 CHECKPOINT= VIZ=0 TENSORS=0 MEMORY= REASONER= MODEL=
LOCKSTEP=0
GRACE_S=${LILO_STOP_GRACE_S:-10}
TYPES=() WITHOUT=()
while [[ $# -gt 0 ]]; do
  case "$1" in
    --data) DATA=$2; shift 2 ;;
    --split) SPLIT=$2; shift 2 ;;
    --per-type) PER_TYPE=$2; shift 2 ;;
    --record) RECORD=$2; shift 2 ;;
    --record-tensors) TENSORS=1; shift ;;
    --max-iterations) MAX_IT=$2; shift 2 ;;
    --checkpoint) CHECKPOINT=$2; shift 2 ;;
    --viz) VIZ=1; shift ;;
    --memory) MEMORY=$2; shift 2 ;;
    --reasoner) REASONER=$2; shift 2 ;;
    --model) MODEL=$2; shift 2 ;;
    --lockstep) LOCKSTEP=1; shift ;;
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
ros_ok() { "$PY" -c 'import rclpy, lilo_msgs.msg' >/dev/null 2>&1; }
if [[ $MODE == auto ]]; then
  if ros_ok; then MODE=ros; else MODE=inprocess; fi
fi

if [[ $MODE == inprocess ]]; then
  args=(--data "$DATA" --split "$SPLIT" --per-type "$PER_TYPE" --max-iterations "$MAX_IT")
  [[ -n $RECORD ]] && args+=(--record "$RECORD")
  [[ $TENSORS == 1 ]] && args+=(--record-tensors)
  [[ $VIZ == 1 ]] && args+=(--viz)
  [[ -n $CHECKPOINT ]] && args+=(--checkpoint "$CHECKPOINT")
  [[ -n $MEMORY ]] && args+=(--memory "$MEMORY")
  [[ -n $REASONER ]] && args+=(--reasoner "$REASONER")
  [[ -n $MODEL ]] && args+=(--model "$MODEL")
  [[ $LOCKSTEP == 1 ]] && args+=(--lockstep)
  [[ ${#TYPES[@]} -gt 0 ]] && args+=(--types "${TYPES[@]}")
  [[ ${#WITHOUT[@]} -gt 0 ]] && args+=(--without "${WITHOUT[@]}")
  echo "bringup: lockstep host (one process)" >&2
  exec "$PY" -m lilo_bringup.graph_runner "${args[@]}"
fi

# --- ROS mode: one process per node --------------------------------------------------------------------
ros_ok || { echo "bringup: --ros needs rclpy and lilo_msgs importable by $PY (make venv, or ROS 2 Jazzy and install/setup.bash sourced)" >&2; exit 2; }
skip() { local n; for n in "${WITHOUT[@]}"; do [[ $n == "$1" ]] && return 0; done; return 1; }

# The node table (lilo_bringup/nodes.py): key executable package available frame_subscriber acknowledges optional
# needs_memory command params
TABLE=$("$PY" -m lilo_bringup.nodes) || { echo "bringup: cannot read the node table (lilo_bringup)" >&2; exit 2; }
declare -A CMD=() PARAMS=() MODULE=()
ORDER=() WAIT=() MIN_SUBS=0
while read -r key exe pkg available frame ack optional needs_memory command params; do
  CMD[$exe]=$command PARAMS[$exe]=$params MODULE[$exe]=$pkg.$exe
  [[ $key == sim_bridge || $key == recorder ]] && continue
  skip "$key" && continue
  [[ $optional == 1 && $VIZ == 0 ]] && continue
  [[ $needs_memory == 1 && -z $MEMORY ]] && continue
  if [[ $available == 0 ]]; then echo "bringup: $exe is not installed; running without it" >&2; continue; fi
  ORDER+=("$exe")
  [[ $ack == 1 ]] && WAIT+=("$exe")
  MIN_SUBS=$((MIN_SUBS + frame))
done <<< "$TABLE"
ORDER+=(sim_bridge_node)   # the clock source last: it waits for the others anyway
WAIT_FOR=$(IFS=,; echo "${WAIT[*]}")
# --lockstep: each node's lockstep parameters (lilo_bringup.nodes.lockstep_parameters), one `exe name:=value ...` line each
declare -A LOCKSTEP_PARAMS=()
if [[ $LOCKSTEP == 1 ]]; then
  LOCKSTEP_TABLE=$("$PY" -m lilo_bringup.nodes --lockstep) || { echo "bringup: cannot read the lockstep parameters" >&2; exit 2; }
  while read -r exe values; do LOCKSTEP_PARAMS[$exe]=$values; done <<< "$LOCKSTEP_TABLE"
fi
[[ -n $WAIT_FOR ]] || WAIT_FOR="''"   # rcl reads -p values as YAML: an empty value would not be a string

declare -A PIDS=()
# Job control: each node runs in its own process group and keeps the default SIGINT action (background jobs
# of a non-interactive shell would ignore it), so Ctrl-C reaches this script and it stops each group.
set -m

# alive NAME...: whether any process of those nodes' groups still runs (the group leader may be gone while the node lives)
alive() { local name; for name in "$@"; do kill -0 -- "-${PIDS[$name]}" 2>/dev/null && return 0; done; return 1; }

# stop NAME...: SIGINT to those nodes' process groups (the Jazzy shutdown path: close, destroy_node), SIGTERM
# to what is still running after GRACE_S seconds, SIGKILL after another GRACE_S.
stop() {
  local name sig waited
  for sig in INT TERM KILL; do
    for name in "$@"; do kill "-$sig" -- "-${PIDS[$name]}" 2>/dev/null; done
    [[ $sig == KILL ]] && break
    waited=0
    while alive "$@" && (( waited < GRACE_S * 10 )); do sleep 0.1; waited=$((waited + 1)); done
    alive "$@" || break
    echo "bringup: still running after ${GRACE_S}s, sending SIG$( [[ $sig == INT ]] && echo TERM || echo KILL )" >&2
  done
}

# stop_all: every node, then the recorder: on SIGINT it stops taking messages, so what the nodes sent last
# (received, maybe not yet written) must be in before it closes the bag.
stop_all() {
  local name nodes=()
  for name in "${!PIDS[@]}"; do [[ $name != recorder_node ]] && nodes+=("$name"); done
  [[ ${#nodes[@]} -gt 0 ]] && stop "${nodes[@]}"
  [[ -n ${PIDS[recorder_node]:-} ]] && stop recorder_node
  for name in "${!PIDS[@]}"; do wait "${PIDS[$name]}" 2>/dev/null; done
}
# Ctrl-C, `kill`, and a hang-up (the terminal or the ssh session gone) stop every node; without the HUP trap an
# ssh drop would end this script and leave every node (each in its own process group) running.
trap 'echo "bringup: Ctrl-C, stopping every node" >&2; stop_all; exit 130' INT TERM
trap 'echo "bringup: hang-up (SIGHUP), stopping every node" >&2; stop_all; exit 129' HUP

# start NAME CMD...: run CMD with its output prefixed by [NAME]. The prefixer ignores SIGINT, so what a node
# prints while it shuts down on Ctrl-C still gets through.
start() {
  local name=$1; shift
  ( "$@" 2>&1 | (trap '' INT; sed -u "s/^/[$name] /") ) &
  PIDS[$name]=$!
}

# node_cmd EXE: the installed executable, or `python -m <module>` where none is installed.
node_cmd() { if [[ ${CMD[$1]} != - ]]; then echo "${CMD[$1]}"; else echo "$PY -m ${MODULE[$1]}"; fi; }
RECORDING=false
if [[ -n $RECORD ]]; then
  RECORDING=true
  rec=(-p "bag:=$RECORD")
  [[ $TENSORS == 1 ]] && rec+=(-p "exclude_topics:=''")
  # shellcheck disable=SC2046  # node_cmd's words: an executable, or the interpreter, -m and the module
  start recorder_node $(node_cmd recorder_node) --ros-args --params-file "${PARAMS[recorder_node]}" "${rec[@]}"
fi
for exe in "${ORDER[@]}"; do
  params=${PARAMS[$exe]}
  [[ $params != - ]] || { echo "bringup: no config/$exe.param.yaml installed for $exe" >&2; stop_all; exit 2; }
  extra=()
  case $exe in
    sim_bridge_node)
      extra=(-p "data_dir:=$DATA" -p "split:=$SPLIT" -p "per_type:=$PER_TYPE" -p "max_iterations:=$MAX_IT"
             -p "wait_for_nodes:=$WAIT_FOR" -p "min_subscriptions:=$MIN_SUBS"
             -p "wait_for_recorder:=$RECORDING")
      [[ ${#TYPES[@]} -gt 0 ]] && extra+=(-p "scenario_types:=$(IFS=,; echo "${TYPES[*]}")") ;;
    encoder_node) [[ -n $CHECKPOINT ]] && extra=(-p "checkpoint:=$CHECKPOINT") ;;
    perception_node) [[ -n $MEMORY ]] && extra=(-p "publish_description:=true") ;;
    memory_node) extra=(-p "memory:=$MEMORY" -p "data_dir:=$DATA") ;;
    reasoner_node) [[ -n $REASONER ]] && extra+=(-p "backend:=$REASONER")
                   [[ -n $MODEL ]] && extra+=(-p "model:=$MODEL") ;;
  esac
  for value in ${LOCKSTEP_PARAMS[$exe]:-}; do extra+=(-p "$value"); done
  # shellcheck disable=SC2046
  start "$exe" $(node_cmd "$exe") --ros-args --params-file "$params" "${extra[@]}"
done

# sim_bridge finishing ends the run; any other process exiting first is a dead node. A short sleep, not
# `wait -n`: a signal that lands just before `wait -n` blocks stays pending until some node exits (seen once
# in a whole-suite run: a SIGHUP never ran its trap), while after a sleep bash runs the trap at once; bash
# reaps an exited node itself, so `kill -0` below sees it gone.
status=0
while true; do
  sleep 0.2
  for name in "${!PIDS[@]}"; do
    if ! kill -0 "${PIDS[$name]}" 2>/dev/null; then
      wait "${PIDS[$name]}"; code=$?
      unset "PIDS[$name]"
      if [[ $name == sim_bridge_node && $code -eq 0 ]]; then
        echo "bringup: sim_bridge finished every scenario; stopping the other nodes" >&2
      elif [[ $name == sim_bridge_node ]]; then
        # exit code 1: the graph never became ready, or the last results were not acknowledged (its log says which)
        echo "bringup: sim_bridge failed (exit code $code); stopping the other nodes" >&2
        status=1
      else
        echo "bringup: node $name died (exit code $code); stopping the other nodes" >&2
        status=1
      fi
      stop_all
      exit $status
    fi
  done
done
