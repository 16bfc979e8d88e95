"""scripts/bringup.sh: the in-process path prints scores; the ROS path (exercised with stand-in executables in
a colcon install's layout on AMENT_PREFIX_PATH) starts one installed executable with its ``--params-file`` per
installed node of lilo_bringup/nodes.py, wires sim_bridge's handshake, records with the recorder node, reports
a node that dies by name, stops every node cleanly on Ctrl-C and escalates to SIGTERM and SIGKILL when a node
does not stop. The real nodes under real rclpy and Fast DDS: tests/test_graph_dds.py."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from lilo_bringup.nodes import NODES as GRAPH_NODES
from lilo_bringup.nodes import RECORDER, SIM_BRIDGE

REPO = Path(__file__).resolve().parents[1]
BRINGUP = REPO / 'scripts' / 'bringup.sh'
#: What bringup starts without --memory: every installed node but the display and the LiloDriver stages.
NODES = tuple(n.executable for n in GRAPH_NODES if n.available and not n.optional and not n.needs_memory) + (
    'sim_bridge_node',
)


@pytest.fixture()
def fake_ros(tmp_path):
    node = tmp_path / 'fake_node.py'
    node.write_text(
        textwrap.dedent("""
        import os, signal, sys, time
        name = sys.argv[1]
        if os.environ.get("FAKE_STUBBORN") == name:
            signal.signal(signal.SIGINT, signal.SIG_IGN)
            signal.signal(signal.SIGTERM, signal.SIG_IGN)
        print(f"{name} up {' '.join(sys.argv[2:])}", flush=True)
        start = time.time()
        try:
            while True:
                time.sleep(0.05)
                if time.time() - start > 120.0:  # a failed test leaves no node behind
                    sys.exit(5)
                if os.environ.get("FAKE_DIE") == name and time.time() - start > 1.0:
                    sys.exit(3)
                if name == "sim_bridge_node" and os.environ.get("FAKE_FINISH") and time.time() - start > 1.0:
                    print("scenario done", flush=True)
                    sys.exit(0)
        except KeyboardInterrupt:
            print(f"{name} stopped cleanly", flush=True)
    """)
    )
    # A colcon install's layout (install/<pkg>/lib/<pkg>/<exe>, share/<pkg>/config, the ament index marker)
    # with stand-in executables: bringup finds each one through AMENT_PREFIX_PATH, as `ros2 run` would.
    prefixes = []
    for n in (SIM_BRIDGE, *GRAPH_NODES, RECORDER):
        prefix = tmp_path / 'prefix' / n.package
        exe = prefix / 'lib' / n.package / n.executable
        exe.parent.mkdir(parents=True, exist_ok=True)
        exe.write_text(f'#!/usr/bin/env bash\nexec "{sys.executable}" "{node}" {n.executable} "$@"\n')
        exe.chmod(0o755)
        config = prefix / 'share' / n.package / 'config' / f'{n.executable}.param.yaml'
        config.parent.mkdir(parents=True, exist_ok=True)
        config.write_text(f'{n.executable}:\n  ros__parameters: {{}}\n')
        marker = prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / n.package
        marker.parent.mkdir(parents=True, exist_ok=True)
        marker.touch()
        prefixes.append(str(prefix))
    return {**os.environ, 'AMENT_PREFIX_PATH': os.pathsep.join(dict.fromkeys(prefixes))}


def start(env, *extra, sigint_ignored=False):
    """``sigint_ignored``: start it as ``nohup ... &`` from a script does, with SIGINT ignored on entry."""
    ignore = ['bash', '-c', 'trap "" INT; exec "$@"', 'ignore-sigint'] if sigint_ignored else []
    # SIGHUP at its default (and unblocked: env --default-signal does both), as from a terminal or an ssh session:
    # under a pytest run by nohup bash would inherit it ignored, and a non-interactive bash cannot trap a signal
    # ignored on entry (nohup's wish is then kept): the hang-up test would time out (test_a_hang_up_stops_every_node)
    return subprocess.Popen(
        [
            'env',
            '--default-signal=HUP',
            *ignore,
            'bash',
            str(BRINGUP),
            '--ros',
            '--data',
            '/data',
            '--split',
            'val14',
            '--per-type',
            '2',
            *extra,
        ],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def wait_for_nodes(proc, count):
    lines = []
    while sum(' up ' in line for line in lines) < count:
        line = proc.stdout.readline()
        assert line, f'bringup ended before {count} nodes were up: {"".join(lines)}'
        lines.append(line)
    return lines


def test_every_node_gets_its_own_process_and_param_file(fake_ros):
    proc = start({**fake_ros, 'FAKE_FINISH': '1'}, '--record', '/tmp/x')
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    packages = {n.executable: n.package for n in GRAPH_NODES} | {'sim_bridge_node': 'lilo_sim_bridge'}
    for exe in NODES:
        pkg = packages[exe]
        assert f'[{exe}] {exe} up --ros-args --params-file ' in out
        assert f'/prefix/{pkg}/share/{pkg}/config/{exe}.param.yaml' in out
    assert 'data_dir:=/data' in out and 'per_type:=2' in out
    # the recorder node subscribes every topic over the middleware (its param file leaves the tensors out)
    assert '[recorder_node] recorder_node up --ros-args --params-file ' in out
    assert '/prefix/lilo_bringup/share/lilo_bringup/config/recorder_node.param.yaml -p bag:=/tmp/x' in out
    # sim_bridge waits for the acknowledging nodes, the frame subscribers and the recorder
    acks = ','.join(n.executable for n in GRAPH_NODES if n.executable in NODES and n.acknowledges)
    subs = sum(n.frame_subscriber for n in GRAPH_NODES if n.available and not n.optional)
    assert f'wait_for_nodes:={acks} -p min_subscriptions:={subs} -p wait_for_recorder:=true' in out
    for n in GRAPH_NODES:
        if not n.available:
            assert f'bringup: {n.executable} is not installed; running without it' in out
    assert 'sim_bridge finished every scenario' in out
    assert all(f'[{exe}] {exe} stopped cleanly' in out for exe in NODES if exe != 'sim_bridge_node')
    # the recorder stops last, once every node is gone (what they sent last is in the bag)
    assert out.rindex('stopped cleanly') == out.index('[recorder_node] recorder_node stopped cleanly') + len(
        '[recorder_node] recorder_node '
    )


def test_a_dying_node_is_reported_by_name(fake_ros):
    proc = start({**fake_ros, 'FAKE_DIE': 'planner_node'})
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert 'bringup: node planner_node died (exit code 3)' in out
    assert '[sim_bridge_node] sim_bridge_node stopped cleanly' in out


def test_ctrl_c_stops_every_node(fake_ros):
    proc = start(fake_ros, '--without', 'encoder')
    wait_for_nodes(proc, 3)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert 'Ctrl-C, stopping every node' in out
    for exe in ('perception_node', 'planner_node', 'sim_bridge_node'):
        assert f'[{exe}] {exe} stopped cleanly' in out
    assert 'encoder_node up' not in out


@pytest.mark.parametrize('runner', ['hup_default', 'hup_ignored_and_blocked'])
def test_a_hang_up_stops_every_node(fake_ros, runner):
    # an ssh drop sends SIGHUP: the nodes run in their own process groups and would outlive the script.
    # 'hup_ignored_and_blocked': the test runner started under nohup (SIGHUP ignored; blocked too, to be safe). A
    # non-interactive bash cannot trap a signal ignored on entry: the HUP trap is a no-op and bringup never stops,
    # the timeout seen here in 2 of 2 whole-suite runs on 2026-12-23 (before start() reset SIGHUP; reproduced
    # with that code only so, not by load nor by the tests before it). start() resets SIGHUP for bringup.
    restore = None
    if runner == 'hup_ignored_and_blocked':
        restore = (
            signal.signal(signal.SIGHUP, signal.SIG_IGN),
            signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGHUP}),
        )
    try:
        proc = start(fake_ros)
    finally:
        if restore:
            signal.signal(signal.SIGHUP, restore[0])
            signal.pthread_sigmask(signal.SIG_SETMASK, restore[1])
    wait_for_nodes(proc, len(NODES))
    time.sleep(0.3)
    proc.send_signal(signal.SIGHUP)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 129, out
    assert 'hang-up (SIGHUP), stopping every node' in out
    for exe in NODES:
        assert f'[{exe}] {exe} stopped cleanly' in out


def test_a_failing_sim_bridge_fails_the_run(fake_ros):
    # sim_bridge exits 1 when the graph never became ready or its results were not acknowledged
    proc = start({**fake_ros, 'FAKE_DIE': 'sim_bridge_node'})
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 1
    assert 'bringup: sim_bridge failed (exit code 3); stopping the other nodes' in out
    assert '[planner_node] planner_node stopped cleanly' in out


def test_ctrl_c_stops_every_node_when_started_with_sigint_ignored(fake_ros):
    proc = start(fake_ros, sigint_ignored=True)
    wait_for_nodes(proc, len(NODES))
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, out
    assert 'still running after' not in out  # every node took SIGINT itself: no escalation
    for exe in NODES:
        assert f'[{exe}] {exe} stopped cleanly' in out


def test_without_acknowledging_nodes_sim_bridge_waits_for_none(fake_ros):
    proc = start({**fake_ros, 'FAKE_FINISH': '1'}, '--without', 'planner', 'perception', 'encoder')
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 0, out
    assert "wait_for_nodes:='' -p min_subscriptions:=0 -p wait_for_recorder:=false" in out


def test_inprocess_run_prints_each_score(small_dataset):
    proc = subprocess.run(
        [
            'bash',
            str(BRINGUP),
            '--inprocess',
            '--data',
            str(small_dataset),
            '--split',
            'val14',
            '--per-type',
            '1',
            '--types',
            'stopping_with_lead',
            '--max-iterations',
            '5',
            '--without',
            'encoder',
            'perception',
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr
    assert 'stopping_with_lead' in proc.stdout and ' score ' in proc.stdout
    assert '1 scenario(s), mean score' in proc.stdout


def test_a_node_that_ignores_sigint_and_sigterm_is_killed_after_the_grace_period(fake_ros):
    proc = start({**fake_ros, 'FAKE_STUBBORN': 'planner_node', 'LILO_STOP_GRACE_S': '1'})
    wait_for_nodes(proc, len(NODES))
    time.sleep(0.3)
    began = time.monotonic()
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert 'still running after 1s, sending SIGTERM' in out and 'still running after 1s, sending SIGKILL' in out
    assert '[planner_node] planner_node stopped cleanly' not in out
    assert '[perception_node] perception_node stopped cleanly' in out
    assert time.monotonic() - began < 30


def test_the_deploy_docs_name_every_node_of_the_table():
    text = (REPO / 'docs' / 'deploy.md').read_text()
    for n in GRAPH_NODES:
        assert n.key in text, n.key
