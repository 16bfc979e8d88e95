"""Every node of the graph under real rclpy and Fast DDS, each in its own process started as
``python -m <module> --ros-args --params-file <its packaged YAML>`` (the Jazzy wheels of ``make venv``).

Seen from a probe node over DDS: each node has exactly the endpoints it has on the lockstep host (the same
node class on the other host), with the contract's reliability and durability (``topics.py``; a remote
endpoint's history depth is not part of DDS discovery), its parameters hold the packaged YAML's values and
carry the schema's ranges as read-only descriptors, every node on sim time subscribes sim_bridge's ``/clock``
(rclpy's time source) and no other does, the nodes that announce readiness are up on ``/lilo/graph/ready``,
and every one exits 0 on SIGINT. An out-of-range value is refused by rclpy at declaration, and the node
stops with the clean ConfigError naming the parameter (defect 7 of issue 24).
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from lilo_bringup.nodes import NODES, RECORDER, SIM_BRIDGE
from lilo_common.runtime import topics
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_common.runtime.parameters import load_param_file

GRAPH = (SIM_BRIDGE, *NODES, RECORDER)
CONTRACT = {t.name: t for t in topics.TOPICS}
#: What every rclpy node has besides its own endpoints (and its parameter services; a node on sim time also
#: subscribes /clock, through rclpy's time source).
RCLPY_TOPICS = {'/rosout', '/parameter_events'}
DISCOVERY_TIMEOUT_S = 240.0  # a bound against hangs: seven interpreters import torch and numba on 2 cores


def ros_value(value) -> str:
    """A ``-p name:=value`` value as rcl reads it (YAML)."""
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, str):
        return f"'{value}'" if value == '' else value
    return repr(value)


@pytest.fixture(scope='module')
def overrides(small_dataset, tmp_path_factory):
    from lilo_bringup.regression_bags import seeded_checkpoint, serving_copy

    tmp = tmp_path_factory.mktemp('dds_nodes')
    return {
        # waits for a node that never comes, so it publishes no scenario while the probe looks
        SIM_BRIDGE.executable: {
            'data_dir': str(small_dataset),
            'split': 'val14',
            'wait_for_nodes': 'nobody_node',
            'min_subscriptions': 0,
        },
        'encoder_node': {'checkpoint': str(seeded_checkpoint(tmp / 'seeded.pt'))},
        'memory_node': {'memory': str(serving_copy(tmp / 'memory.db')), 'data_dir': str(small_dataset)},
        'reasoner_node': {'backend': 'memory_vote'},
        'perception_node': {'publish_description': True},
        RECORDER.executable: {'bag': str(tmp / 'bag')},
    }


def node_command(n, extra: dict) -> list[str]:
    params = n.param_file()
    assert params is not None, f'{n.executable}: no packaged param file'
    args = [a for k, v in extra.items() for a in ('-p', f'{k}:={ros_value(v)}')]
    return [sys.executable, '-m', n.module, '--ros-args', '--params-file', str(params), *args]


@pytest.fixture(scope='module')
def processes(ros_env, overrides):
    procs = {
        n.executable: subprocess.Popen(
            node_command(n, overrides.get(n.executable, {})),
            env=ros_env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for n in GRAPH
    }
    yield procs
    for proc in procs.values():  # what a failed test left running
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=60)


@pytest.fixture(scope='module')
def probe(ros_env, processes):
    """A probe node in this process that has discovered every node's endpoints."""
    from lilo_common.runtime.rclpy_host import GraphProbe

    with GraphProbe('lilo_test_probe') as graph:
        names = {n.executable for n in GRAPH}
        deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
        while True:
            dead = {name: p.returncode for name, p in processes.items() if p.poll() is not None}
            assert not dead, f'nodes exited early: {dead}: ' + ''.join(processes[n].stdout.read() for n in dead)
            seen = graph.node_names()
            # up = its services exist (created at construction's end, after every endpoint of the node)
            if names <= seen and all(graph.services(n) for n in names) and graph.settled(names):
                break
            assert time.monotonic() < deadline, f'not discovered in {DISCOVERY_TIMEOUT_S} s: {names - seen}'
            graph.spin(0.2)
        yield graph


@pytest.fixture(scope='module')
def lockstep(overrides, tmp_path_factory):
    """Each node's endpoints on the lockstep host (the recorder writing a bag of its own)."""
    tmp = tmp_path_factory.mktemp('dds_nodes_lockstep')
    found = {}
    for n in GRAPH:
        extra = {**overrides.get(n.executable, {})}
        if n is RECORDER:
            extra['bag'] = str(tmp / 'bag')
        graph = LockstepGraph()
        graph.add_node(n.load(), extra)
        found[n.executable] = graph.endpoints(n.executable)
        graph.close()
    return found


@pytest.mark.parametrize('n', GRAPH, ids=lambda n: n.key)
def test_each_node_has_its_lockstep_endpoints_with_the_contract_qos(n, probe, lockstep):
    want = lockstep[n.executable]
    got = probe.endpoints(n.executable)
    assert got['publishes'] - RCLPY_TOPICS == want['publishes']
    assert got['subscribes'] - RCLPY_TOPICS - {topics.CLOCK.name} == want['subscribes'] - {topics.CLOCK.name}
    assert {s for s in got['services'] if not s.startswith(f'/{n.executable}/')} == want['services']
    for name in (want['publishes'] | want['subscribes']) - RCLPY_TOPICS:
        qos = CONTRACT[name].qos
        for reliable, transient_local in probe.qos(name, n.executable):
            assert (reliable, transient_local) == (qos.reliable, qos.transient_local), (n.executable, name)


@pytest.mark.parametrize('n', GRAPH, ids=lambda n: n.key)
def test_parameters_hold_the_packaged_yaml_with_read_only_ranged_descriptors(n, probe, overrides):
    cls = n.load()
    want = {**load_param_file(n.param_file(), n.executable), **overrides.get(n.executable, {})}
    got = probe.parameters(n.executable, sorted(want))
    assert got == want
    for spec, (read_only, low, high) in zip(
        cls.PARAMETERS, probe.ranges(n.executable, [s.name for s in cls.PARAMETERS])
    ):
        assert read_only, spec.name
        if spec.type in (int, float) and (spec.minimum is not None or spec.maximum is not None):
            if spec.minimum is not None:
                assert low == spec.minimum, spec.name
            if spec.maximum is not None:
                assert high == spec.maximum, spec.name
        else:
            assert (low, high) == (None, None), spec.name


def test_every_node_on_sim_time_subscribes_the_clock_sim_bridge_publishes(probe, lockstep):
    assert probe.publishers(topics.CLOCK.name) == {SIM_BRIDGE.executable}
    on_sim_time = {n.executable for n in GRAPH if load_param_file(n.param_file(), n.executable)['use_sim_time']}
    assert on_sim_time == {n.executable for n in GRAPH} - {SIM_BRIDGE.executable, RECORDER.executable}
    for n in GRAPH:
        # the recorder reads /clock as a message (the bag's timeline), not as its node clock
        reads_clock = topics.CLOCK.name in lockstep[n.executable]['subscribes']
        subscribed = topics.CLOCK.name in probe.endpoints(n.executable)['subscribes']
        assert subscribed is (n.executable in on_sim_time or reads_clock), n.executable


def test_the_nodes_that_announce_readiness_are_up(probe, lockstep):
    announcing = {n.executable for n in GRAPH if topics.READY.name in lockstep[n.executable]['publishes']}
    assert {'perception_node', 'planner_node'} <= announcing
    up = probe.ready_nodes(wait_s=5.0)
    assert announcing <= up, announcing - up


def test_every_node_exits_0_on_sigint(probe, processes, overrides):
    for proc in processes.values():
        proc.send_signal(signal.SIGINT)
    for name, proc in processes.items():
        out, _ = proc.communicate(timeout=120)
        assert proc.returncode == 0, f'{name} exited {proc.returncode}:\n{out[-3000:]}'
        assert 'Traceback' not in out, f'{name}:\n{out[-3000:]}'
    # the recorder closed its bag on SIGINT: a complete rosbag2 under its name
    assert (Path(overrides[RECORDER.executable]['bag']) / 'metadata.yaml').is_file()


def test_an_out_of_range_parameter_stops_the_node_with_a_clean_error(ros_env):
    planner = next(n for n in NODES if n.key == 'planner')
    proc = subprocess.run(
        node_command(planner, {'rate_hz': 500.0}), env=ros_env, capture_output=True, text=True, timeout=300
    )
    assert proc.returncode == 2, proc.stderr[-3000:]
    assert "planner_node: error: planner_node: parameter 'rate_hz' is outside its range [0.5, 50.0]" in proc.stderr
    assert 'Traceback' not in proc.stderr
