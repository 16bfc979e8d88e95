"""Run the node graph (sim_bridge and the nodes of :mod:`lilo_bringup.nodes`) on the lockstep host, in one process.

This is the ROS-less path of ``scripts/bringup.sh --inprocess`` and of ``lilo eval --graph``: the same node
classes ``ros2 run`` starts, with their packages' param files, on simulated clocks. ``--record DIR``
writes every publication to a rosbag2 (MCAP, zstd chunks; the scene tensors only with ``--record-tensors``).
Prints each scenario's CLS-NR score as it finishes.

    python -m lilo_bringup.graph_runner --data DIR --split val14 --per-type 1 [--record BAG] [--viz]
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
from collections.abc import Callable
from pathlib import Path

from lilo_bringup.nodes import (
    NODES,
    SIM_BRIDGE,
    default_nodes,
    lockstep_parameters,
    node,
    planner_waits_for_decisions,
)
from lilo_common.cli import describe_os_error
from lilo_common.errors import ConfigError, DataError, LiloError
from lilo_common.messages import codecs
from lilo_common.runtime import topics
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_common.runtime.recorder import BagRecorder
from lilo_common.stopping import raise_interrupt


def merge_overrides(base: dict[str, dict], more: dict[str, dict]) -> dict[str, dict]:
    """Per-node parameter overrides: ``more``'s values over ``base``'s, node by node (a node's other keys stay)."""
    out = {name: dict(values) for name, values in base.items()}
    for name, values in more.items():
        out.setdefault(name, {}).update(values)
    return out


def bridge_wiring(keys) -> dict:
    """sim_bridge's handshake parameters for a graph of ``keys``: whom to wait for, how many subscriptions."""
    members = [node(k) for k in keys]
    return {
        'wait_for_nodes': ','.join(n.executable for n in members if n.acknowledges),
        'min_subscriptions': sum(n.frame_subscriber for n in members),
    }


def build_graph(
    data_dir,
    split: str,
    *,
    per_type: int | None = None,
    types: list[str] | None = None,
    tokens: list[str] | None = None,
    nodes=None,
    max_iterations: int = 0,
    output_dir: str | Path | None = None,
    overrides: dict[str, dict] | None = None,
) -> LockstepGraph:
    """A lockstep graph holding sim_bridge and ``nodes`` (keys of :data:`lilo_bringup.nodes.NODES`; default:
    every installed one); ``overrides`` maps a node name to parameter values."""
    overrides = overrides or {}
    keys = default_nodes() if nodes is None else tuple(nodes)
    order = [n.key for n in NODES]
    graph = LockstepGraph()
    for key in sorted(keys, key=lambda k: order.index(node(k).key)):
        cls = node(key).load()
        graph.add_node(cls, overrides.get(cls.NAME))
    bridge = {
        'data_dir': str(data_dir),
        'split': split,
        'per_type': int(per_type or 0),
        'scenario_types': ','.join(types or []),
        'scenario_tokens': ','.join(tokens or []),
        'max_iterations': int(max_iterations),
        'auto_advance': True,
        'shutdown_when_done': True,
        'output_dir': str(output_dir or ''),
        'wait_for_recorder': False,  # the lockstep recorder is a tap: it sees every publication
        **bridge_wiring(keys),
    }
    bridge.update(overrides.get(SIM_BRIDGE.executable, {}))
    graph.add_node(SIM_BRIDGE.load(), bridge)
    return graph


#: Left out of a bag unless asked for: the scene tensors are most of its size.
HEAVY_TOPICS = (topics.SCENE_TENSORS.name,)


def run_graph(
    graph: LockstepGraph,
    record: str | Path | None = None,
    on_result: Callable[[codecs.ScenarioResultData], None] | None = None,
    record_tensors: bool = False,
) -> list[codecs.ScenarioResultData]:
    """Spin ``graph`` until sim_bridge has run every scenario; the results in scenario order. LiloError when
    sim_bridge stopped the run as a failure (the graph never became ready, a result was never acknowledged)."""
    recorder = BagRecorder(record, exclude=() if record_tensors else HEAVY_TOPICS) if record else None
    if recorder is not None:
        graph.tap(recorder.record)
    if on_result is not None:
        graph.tap(
            lambda topic, _type, msg, _t, _q: (
                topic == topics.SCENARIO_RESULT.name and on_result(codecs.msg_to_scenario_result(msg))
            )
        )
    try:
        graph.spin()
    finally:
        if recorder is not None:
            recorder.close()
        graph.close()
    if graph.failed:
        raise LiloError(f'sim_bridge stopped the run: {graph.shutdown_reason}')
    return list(graph.nodes['sim_bridge_node'].results)


def graph_planner(planner_name: str) -> tuple[str, str]:
    """The planner node's (variant, behavior) for a ``lilo eval`` planner name; ConfigError if it has none.
    LiloDriver's planner node starts with the default behavior until the reasoner's first command."""
    if planner_name == LILODRIVER:
        return 'pdm_closed', 'default'
    from lilo_planner.variants import parse_planner_name

    try:
        return parse_planner_name(planner_name)
    except ConfigError as err:
        raise ConfigError(f'--graph drives the planner node: {err}') from None


#: LiloDriver through the graph: every stage a node (sim_bridge + these five).
LILODRIVER = 'lilodriver'
LILODRIVER_NODES = ('perception', 'encoder', 'memory', 'reasoner', 'planner')


def lilodriver_overrides(
    memory: str,
    reasoner: str | None = None,
    model: str | None = None,
    checkpoint: str | None = None,
    lockstep: bool = False,
) -> dict[str, dict]:
    """Parameters that make the five nodes LiloDriver on ``memory``: the memory's own encoder checkpoint (or
    ``checkpoint``, a copy of it elsewhere; another encoder is a DataError naming both, since the memory node
    would refuse its every embedding), the reasoner deciding in its callback (``blocking``: the lockstep host
    then gives the direct run's timing); ``lockstep``: the graph waits for the model instead of its deadline
    (:func:`lilo_bringup.nodes.lockstep_parameters`, the same as bringup's ``--lockstep`` under DDS). A missing
    or corrupt memory is a LiloError."""
    from lilo_bringup.lilodriver.factory import DEFAULT_REASONER
    from lilo_encoder.encoder_node import file_hash
    from lilo_memory.bank import MemoryBank

    with MemoryBank.open(str(memory), readonly=True) as bank:  # not the factory's cached one: closed here
        if checkpoint and file_hash(Path(checkpoint)) != bank.encoder_hash:
            raise DataError(
                f'--checkpoint {checkpoint} is not the encoder of memory {memory} (hash {file_hash(Path(checkpoint))}, '
                f"memory {bank.encoder_hash}); leave --checkpoint out to use the memory's own"
            )
        encoder = str(checkpoint or bank.encoder_path)
    overrides = {
        **planner_waits_for_decisions(),  # the lockstep host, as the direct run: decisions drive their own frame
        'perception_node': {'publish_description': True},
        'encoder_node': {'checkpoint': encoder, 'threads': 1},
        'memory_node': {'memory': str(memory)},
        'reasoner_node': {
            'backend': reasoner or DEFAULT_REASONER,
            'blocking': True,
            **({'model': model} if model else {}),
        },
    }
    return merge_overrides(overrides, lockstep_parameters()) if lockstep else overrides


class DecisionTap:
    """The reasoner's decisions as :class:`~lilo_bringup.lilodriver.planner.DecisionRecord`, read off the graph's
    topics (the retrieval of the frame decided on, the decision's stamp, gives its cluster and neighbours: under
    DDS the next frame's may come first; times count from the first decision, which the reasoner makes at the
    scenario start)."""

    def __init__(self):
        self.records = []
        self._retrievals = {}  # frame stamp -> retrieval, since the last decision
        self._start_us = None

    def __call__(self, topic, _type, msg, _t, _q) -> None:
        from lilo_bringup.lilodriver.planner import DecisionRecord, neighbour_dict
        from lilo_memory.retrieval_msg import msg_to_retrieval
        from lilo_reasoner.candidates import build_candidates

        if topic == topics.MEMORY_RETRIEVAL.name:
            self._retrievals[codecs.stamp_us(msg)] = msg_to_retrieval(msg)
        elif topic == topics.REASONER_DECISION.name:
            cmd = codecs.msg_to_behavior_command(msg.command)
            r = self._retrievals.get(cmd.time_us)
            self._retrievals = {t: v for t, v in self._retrievals.items() if t > cmd.time_us}
            if self._start_us is None:  # the first decision is at the scenario start
                self._start_us = cmd.time_us
            t_us = cmd.time_us - self._start_us
            self.records.append(
                DecisionRecord(
                    time_s=round(t_us * 1e-6, 3),
                    iteration=int(round(t_us / 1e5)),
                    cluster_id=int(r.cluster_id) if r else -1,
                    proven_behavior=r.proven_behavior.identity if r and r.proven_behavior else None,
                    neighbours=[neighbour_dict(n) for n in r.neighbours] if r else [],
                    candidates=[c.behavior.identity for c in build_candidates(r)] if r else [],
                    behavior=f'{cmd.name}@{cmd.hash}',
                    parameters=cmd.parameters,
                    rationale=cmd.rationale,
                    backend=msg.backend,
                    model=msg.model,
                    prompt_hash=msg.prompt_hash,
                    fallback_reason=(f'{msg.fallback}: {msg.fallback_detail}' if msg.fallback_detail else msg.fallback)
                    or None,
                    latency_ms={'decision': round(float(msg.latency_ms), 3)},
                )
            )


def simulate_through_graph(
    db_path: str | Path,
    token: str,
    maps_root: str | Path,
    planner_name: str,
    nodes=('planner',),
    memory: str | None = None,
    reasoner: str | None = None,
    model: str | None = None,
    lockstep: bool = False,
    memory_digest: str | None = None,
    decision_code: str | None = None,
):
    """One scenario through the nodes (sim_bridge + ``nodes``): the SimulationHistory ``lilo eval --graph``
    scores exactly as it scores ``run_simulation``'s. ``lilodriver`` runs the five nodes of
    :data:`LILODRIVER_NODES` on ``memory`` with the ``reasoner`` backend; its decisions are in
    ``history.decisions``; ``memory_digest`` and ``decision_code``: the memory content and the decision code
    the evaluation started with (refused if they differ now)."""
    variant, behavior = graph_planner(planner_name)
    overrides = {
        'sim_bridge_node': {'maps_root': str(maps_root)},
        'planner_node': {'variant': variant, 'behavior': behavior},
    }
    tap = None
    if planner_name == LILODRIVER:
        if not memory:
            raise ConfigError('lilodriver through the graph needs --memory M')
        from lilo_bringup.lilodriver.factory import check_decision_code, current_memory

        check_decision_code(decision_code)
        if memory_digest is not None:
            current_memory(str(memory), memory_digest)
        nodes = LILODRIVER_NODES
        overrides = merge_overrides(overrides, lilodriver_overrides(memory, reasoner, model, lockstep=lockstep))
        tap = DecisionTap()
    graph = build_graph('', str(Path(db_path).parent), tokens=[token], nodes=nodes, overrides=overrides)
    if tap is not None:
        graph.tap(tap)
    run_graph(graph)
    history = graph.nodes['sim_bridge_node'].last_history
    if history is None:
        raise LiloError(f'scenario {token} did not finish in the graph')
    if tap is not None:
        history.decisions = tap.records
    return history


def print_result(result: codecs.ScenarioResultData) -> None:
    extra = f'  ({result.fallback_ticks} braking ticks)' if result.fallback_ticks else ''
    print(f'{result.scenario_token}  {result.scenario_type:<40s} score {result.score:6.2f}{extra}', flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='graph_runner', description=__doc__.split('\n\n')[0])
    parser.add_argument('--data', required=True, help='dataset folder (DIR/maps, DIR/splits/<split>)')
    parser.add_argument('--split', required=True)
    parser.add_argument('--per-type', type=int, default=None, help='at most N scenarios per type')
    parser.add_argument('--types', nargs='+', default=None)
    parser.add_argument('--tokens', nargs='+', default=None)
    parser.add_argument('--max-iterations', type=int, default=0, help='ticks per scenario (0: all)')
    parser.add_argument('--record', default=None, metavar='BAGDIR', help='write every topic to a rosbag2 (MCAP)')
    parser.add_argument('--record-tensors', action='store_true', help='keep the scene tensors in the bag')
    parser.add_argument('--viz', action='store_true', help='add the display node (/tf and scene markers)')
    parser.add_argument('--out', default=None, help='write OUT/scenarios/<planner>/<token>.json')
    parser.add_argument('--without', nargs='+', default=[], choices=[n.key for n in NODES], help='leave nodes out')
    parser.add_argument('--checkpoint', default=None, help='encoder checkpoint (default: the packaged one)')
    parser.add_argument('--behavior', default=None, help='planner behavior preset or file')
    parser.add_argument(
        '--memory', default=None, help='a memory (lilo memory init): adds the memory and reasoner nodes'
    )
    parser.add_argument('--reasoner', default=None, help='reasoner backend with --memory (default: llama_cpp)')
    parser.add_argument('--model', default=None, help='GGUF model (path or packaged name) with --memory')
    parser.add_argument(
        '--lockstep', action='store_true', help='with --memory: the reasoner waits for the model, not its deadline'
    )
    parser.add_argument('-v', '--verbose', action='store_true', help='log every node message')
    args = parser.parse_args(argv)
    # Ctrl-C, `kill` and a hang-up stop the graph cleanly (bag closed, nodes closed), even when a script started
    # us in the background, where SIGINT arrives ignored.
    for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        signal.signal(sig, raise_interrupt)  # KeyboardInterrupt, held while numba compiles
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format='[%(name)s] %(levelname)s: %(message)s'
    )
    overrides = {
        'encoder_node': {'checkpoint': args.checkpoint} if args.checkpoint else {},
        'planner_node': {'behavior': args.behavior} if args.behavior else {},
    }
    nodes = [n for n in default_nodes(with_optional=args.viz, with_memory=bool(args.memory)) if n not in args.without]
    absent = [n.key for n in NODES if not n.available and not n.optional and (args.memory or not n.needs_memory)]
    if absent:
        print(f'graph_runner: not installed, running without: {", ".join(absent)}', file=sys.stderr)
    try:
        if args.memory:  # the memory's encoder, or --checkpoint where it is the same file
            more = lilodriver_overrides(args.memory, args.reasoner, args.model, args.checkpoint, args.lockstep)
            overrides = merge_overrides(overrides, more)
        graph = build_graph(
            args.data,
            args.split,
            per_type=args.per_type,
            types=args.types,
            tokens=args.tokens,
            nodes=nodes,
            max_iterations=args.max_iterations,
            output_dir=args.out,
            overrides=overrides,
        )
        results = run_graph(graph, args.record, on_result=print_result, record_tensors=args.record_tensors)
    except LiloError as err:
        print(f'graph_runner: error: {err}', file=sys.stderr)
        return 2
    except OSError as err:
        print(f'graph_runner: error: {describe_os_error(err)}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('graph_runner: interrupted; nodes stopped', file=sys.stderr)
        return 130
    if results:
        mean = sum(r.score for r in results) / len(results)
        print(f'{len(results)} scenario(s), mean score {mean:.2f}' + (f'; bag: {args.record}' if args.record else ''))
    return 0


if __name__ == '__main__':
    sys.exit(main())
