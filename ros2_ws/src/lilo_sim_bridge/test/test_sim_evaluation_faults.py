"""The evaluation under faults: two runs into one OUT, --resume after a fixed failure, junk result files,
SIGKILL of a pooled run, an unreachable Ray address, SIGTERM, --out below a file, non-finite results."""

from __future__ import annotations

import fcntl
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from lilo_common.cli import main as lilo_main
from lilo_common.dataset import load_split, maps_root
from lilo_common.errors import ConfigError, DataError, LiloError
from lilo_common.stopping import terminate_as_interrupt
from lilo_sim_bridge import planner_registry
from lilo_sim_bridge.evaluation import runner
from lilo_sim_bridge.evaluation.results import (
    LOCK_FILE,
    check_record,
    load_finished,
    scenario_dir,
    to_percent,
    write_json_atomic,
)
from lilo_sim_bridge.evaluation.runner import evaluate


def eval_args(data, out, planner='log_replay', *extra):
    return ['eval', '--planner', planner, '--data', str(data), '--split', 'mini', '--out', str(out), *extra]


def test_a_second_planner_into_one_out_is_refused_and_the_first_keeps_its_summary(sim_dataset, tmp_path):
    refs, roots = load_split(sim_dataset, 'mini'), maps_root(sim_dataset)
    evaluate('log_replay', refs, roots, workers=1, out=tmp_path, progress=False)
    summary = (tmp_path / 'summary.json').read_text()
    with pytest.raises(ConfigError, match=r'holds the evaluation of planner log_replay: its summary\.json and report'):
        evaluate('idm', refs, roots, workers=1, out=tmp_path, progress=False)
    assert (tmp_path / 'summary.json').read_text() == summary and not load_finished(tmp_path, 'idm')
    records = load_finished(tmp_path, 'log_replay')
    assert len(records) == 3 and {r['planner'] for r in records.values()} == {'log_replay'}
    (tmp_path / 'summary.json').unlink()  # a run killed before its summary: its records still name it
    with pytest.raises(ConfigError, match='planner log_replay'):
        evaluate('idm', refs, roots, workers=1, out=tmp_path, progress=False)
    evaluate('log_replay', refs, roots, workers=1, out=tmp_path, resume=True, progress=False)  # its own rerun


def test_a_folder_where_a_result_goes_fails_that_scenario_alone(sim_dataset, tmp_path, capsys):
    refs = load_split(sim_dataset, 'mini')
    (scenario_dir(tmp_path, 'log_replay') / f'{refs[0].token}.json').mkdir(parents=True)
    assert lilo_main(eval_args(sim_dataset, tmp_path, 'log_replay', '--workers', '1')) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed['num_scenarios'] == 2 and printed['num_failed'] == 1
    summary = json.loads((tmp_path / 'summary.json').read_text())
    assert 'cannot write its result' in summary['failed'][refs[0].token]
    assert set(load_finished(tmp_path, 'log_replay')) == {r.token for r in refs[1:]}


def test_a_second_evaluation_into_a_busy_out_is_refused(sim_dataset, tmp_path):
    holder = subprocess.Popen(
        [
            sys.executable,
            '-c',
            'import sys, time\n'
            'from lilo_sim_bridge.evaluation.results import OutputLock\n'
            'OutputLock(sys.argv[1], "planner idm").__enter__()\n'
            'print("held", flush=True)\n'
            'time.sleep(120)\n',
            str(tmp_path),
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    refs = load_split(sim_dataset, 'mini')
    try:
        assert holder.stdout.readline().strip() == 'held'
        with pytest.raises(ConfigError, match=rf'another evaluation \(pid {holder.pid}, planner idm'):
            evaluate('log_replay', refs, maps_root(sim_dataset), workers=1, out=tmp_path, progress=False)
        assert not (tmp_path / 'scenarios').exists()
    finally:
        holder.kill()
        holder.wait()
    # the lock is gone with its holder, even one killed
    evaluate('log_replay', refs[:1], maps_root(sim_dataset), workers=1, out=tmp_path, progress=False)


def test_resume_reruns_a_scenario_whose_failure_was_fixed(sim_dataset, tmp_path, monkeypatch):
    refs, roots = load_split(sim_dataset, 'mini'), maps_root(sim_dataset)

    def broken(scenario):
        raise DataError('map layer missing (simulated)')

    monkeypatch.setitem(planner_registry.PLANNERS, 'flaky', broken)
    first = evaluate('flaky', refs, roots, workers=1, out=tmp_path, progress=False)
    assert first['num_failed'] == 3
    monkeypatch.setitem(planner_registry.PLANNERS, 'flaky', planner_registry.PLANNERS['log_replay'])
    again = evaluate('flaky', refs, roots, workers=1, out=tmp_path, resume=True, progress=False)
    assert again['num_failed'] == 0 and again['failed'] == {} and again['num_scenarios'] == 3
    assert all(r['status'] == 'ok' and 'reason' not in r for r in load_finished(tmp_path, 'flaky').values())


def test_resume_reuses_only_the_records_of_the_same_planner_options(sim_dataset, tmp_path, monkeypatch):
    # a planner with options (as LiloDriver's memory) under an entry-point name; it drives as log_replay
    refs, roots = load_split(sim_dataset, 'mini')[:2], maps_root(sim_dataset)
    built = []

    def factory(scenario, memory):
        built.append(memory)
        return planner_registry.PLANNERS['log_replay'](scenario)

    class EntryPoint:
        def load(self):
            return factory

    monkeypatch.setattr(planner_registry, '_entry_point', lambda name: EntryPoint() if name == 'optioned' else None)

    def run(memory):
        built.clear()
        summary = evaluate(
            'optioned',
            refs,
            roots,
            workers=1,
            out=tmp_path,
            resume=True,
            progress=False,
            planner_options={'memory': memory},
        )
        assert summary['num_scenarios'] == 2
        return list(built)

    assert run('a.db') == ['a.db', 'a.db']
    assert run('a.db') == []  # the same options: every record is reused
    assert run('b.db') == ['b.db', 'b.db']  # another memory: nothing of a.db's run is reused
    records = load_finished(tmp_path, 'optioned')
    assert {r['planner_options']['memory'] for r in records.values()} == {'b.db'}
    assert load_finished(tmp_path, 'optioned', {'memory': 'a.db'}) == {}
    assert set(load_finished(tmp_path, 'optioned', {'memory': 'b.db'})) == {r.token for r in refs}


def test_junk_result_files_are_redone_not_a_traceback(sim_dataset, tmp_path, capsys):
    refs = load_split(sim_dataset, 'mini')
    folder = scenario_dir(tmp_path, 'log_replay')
    folder.mkdir(parents=True)
    (folder / f'{refs[0].token}.json').write_text('[1, 2]')
    (folder / f'{refs[1].token}.json').write_text(json.dumps({'planner': 'log_replay', 'token': refs[1].token}))
    (folder / 'stray.json').write_text('[1, 2]')
    assert lilo_main(eval_args(sim_dataset, tmp_path, 'log_replay', '--workers', '1', '--resume')) == 0
    printed = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert printed['num_scenarios'] == 3 and printed['num_failed'] == 0
    assert set(load_finished(tmp_path, 'log_replay')) == {r.token for r in refs}


def test_records_are_checked_and_never_hold_nan(tmp_path):
    good = {
        'planner': 'p',
        'token': 't',
        'scenario_type': 'x',
        'log_name': 'l',
        'map_name': 'm',
        'status': 'ok',
        'score': 0.5,
        'metrics': {'a': 1.0, 'b': None},
        'expert_path': [],
        'ego_path': [],
    }
    assert check_record(good, 'f') is good
    for bad, why in (
        ([1, 2], 'must be a JSON object'),
        ({k: v for k, v in good.items() if k != 'status'}, "lacks the string field 'status'"),
        ({**good, 'score': math.nan}, 'score must be a finite number'),
        ({**good, 'score': 87.0}, r'outside \[0, 1\]'),
        ({**good, 'status': 'failed'}, 'needs a string reason'),
    ):
        with pytest.raises(DataError, match=why):
            check_record(bad, 'f')
    with pytest.raises(DataError, match='non-finite'):
        write_json_atomic(tmp_path / 'x.json', {'score': math.inf})
    assert not (tmp_path / 'x.json').exists()
    assert to_percent(0.8765432109) == 87.654321 and to_percent(None) is None


def test_out_below_a_regular_file_is_one_clear_line(sim_dataset, tmp_path, capsys):
    blocker = tmp_path / 'file'
    blocker.write_text('')
    assert lilo_main(eval_args(sim_dataset, blocker / 'out', 'log_replay', '--workers', '1')) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(blocker) in err[0] and 'Not a directory' in err[0]


def _children(pid: int) -> list[int]:
    try:
        text = Path(f'/proc/{pid}/task/{pid}/children').read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


def _alive(pid: int) -> bool:
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return False
    return stat.rsplit(')', 1)[1].split()[0] != 'Z'


def _holders(path: Path) -> list[str]:
    """The processes with ``path`` open (for the failure message)."""
    found = []
    for fd_dir in Path('/proc').glob('[0-9]*/fd'):
        try:
            if any(os.readlink(fd) == str(path) for fd in fd_dir.iterdir()):
                found.append((fd_dir.parent / 'cmdline').read_text().replace('\0', ' ')[:120])
        except OSError:
            continue
    return found


def _lock_frees(path: Path, timeout_s: float) -> bool:
    """Whether the advisory lock on ``path`` can be taken within ``timeout_s`` (a dying process releases it
    when the kernel has closed its files)."""
    deadline = time.monotonic() + timeout_s
    with open(path) as f:
        while True:
            try:
                fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                if time.monotonic() > deadline:
                    return False
                time.sleep(0.1)
            else:
                fcntl.flock(f, fcntl.LOCK_UN)
                return True


@pytest.mark.skipif(not Path('/proc/self/task').is_dir(), reason='needs /proc')
def test_sigkill_of_a_pooled_evaluation_takes_its_workers_along_and_resume_keeps_its_records(sim_dataset, tmp_path):
    cmd = [sys.executable, '-m', 'lilo_common.cli', *eval_args(sim_dataset, tmp_path, 'pdm_closed', '--workers', '2')]
    parent = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    folder = scenario_dir(tmp_path, 'pdm_closed')
    try:
        deadline = time.monotonic() + 600  # generous: the first record on a busy machine
        workers: list[int] = []
        while time.monotonic() < deadline and parent.poll() is None:
            workers = _children(parent.pid) or workers
            if len(workers) >= 2 and list(folder.glob('[!.]*.json')):
                break
            time.sleep(0.05)
        assert len(workers) >= 2 and parent.poll() is None, 'the pool did not start, or the run ended first'
        assert list(folder.glob('[!.]*.json')), 'no record committed in 600 s'
        parent.kill()
        parent.wait()
        deadline = time.monotonic() + 60  # they exit within PARENT_WATCH_S of a quiet machine
        while any(_alive(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(_alive(w) for w in workers)
        assert _lock_frees(tmp_path / LOCK_FILE, 60.0), f'OUT still locked by {_holders(tmp_path / LOCK_FILE)}'
    finally:
        parent.kill()
        for w in _children(parent.pid):
            os.kill(w, signal.SIGKILL)
    committed = {p.name: p.stat().st_mtime_ns for p in folder.glob('[!.]*.json')}
    assert committed and len(load_finished(tmp_path, 'pdm_closed')) == len(committed)
    refs = load_split(sim_dataset, 'mini')
    summary = evaluate('pdm_closed', refs, maps_root(sim_dataset), workers=1, out=tmp_path, resume=True, progress=False)
    assert summary['num_scenarios'] + summary['num_failed'] == 3
    assert {
        n: t for n, t in ((p.name, p.stat().st_mtime_ns) for p in folder.glob('[!.]*.json')) if n in committed
    } == committed
    assert not list(folder.glob('.*.tmp*'))


def test_a_missing_map_fails_each_scenario_naming_it(sim_dataset, tmp_path):
    empty = tmp_path / 'maps'
    empty.mkdir()
    summary = evaluate('log_replay', load_split(sim_dataset, 'mini'), empty, workers=1, out=tmp_path, progress=False)
    assert summary['num_failed'] == 3 and summary['final_score'] is None
    assert all('sim-test-town' in why for why in summary['failed'].values())


def test_unreachable_ray_address_fails_fast_naming_it(sim_dataset):
    pytest.importorskip('ray')
    refs = load_split(sim_dataset, 'mini')[:1]
    t0 = time.monotonic()
    with pytest.raises(LiloError, match=r'cannot reach Ray at 127\.0\.0\.1:1'):
        evaluate('log_replay', refs, maps_root(sim_dataset), use_ray=True, ray_address='127.0.0.1:1', progress=False)
    assert time.monotonic() - t0 < runner.RAY_CONNECT_TIMEOUT_S  # refused at once, not after the timeout


class HangingRay:
    """A ``ray.init`` that never connects and, like Ray's own connect loop, retries after any Exception."""

    def init(self, **kwargs):
        while True:
            try:
                threading.Event().wait(0.05)
            except Exception:
                pass

    def shutdown(self):
        pass


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


@pytest.fixture
def ray_head():
    """A real Ray head on 127.0.0.1 at a free port (its own session and temp folder, never the machine's
    default cluster), stopped with its whole process group afterwards."""
    import shutil
    import socket
    import tempfile

    pytest.importorskip('ray')
    port, temp = _free_port(), tempfile.mkdtemp(prefix='ray', dir='/tmp')  # short: Ray's socket paths
    cmd = [str(Path(sys.executable).with_name('ray')), 'start', '--head', '--block', f'--port={port}']
    cmd += ['--node-ip-address=127.0.0.1', '--num-cpus=1', '--include-dashboard=false', f'--temp-dir={temp}']
    env = {**os.environ, 'RAY_USAGE_STATS_ENABLED': '0'}
    head = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True)
    try:
        give_up = time.monotonic() + runner.RAY_START_TIMEOUT_S  # generous: a busy machine
        while head.poll() is None and time.monotonic() < give_up:
            try:
                socket.create_connection(('127.0.0.1', port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.5)
        assert head.poll() is None, f'ray start exited with {head.returncode}'
        yield f'127.0.0.1:{port}'
    finally:
        os.killpg(head.pid, signal.SIGTERM)
        try:
            head.wait(timeout=30)
        except subprocess.TimeoutExpired:
            os.killpg(head.pid, signal.SIGKILL)
            head.wait()
        shutil.rmtree(temp, ignore_errors=True)


def test_ray_address_of_a_real_head_runs_the_evaluation(sim_dataset, tmp_path, ray_head):
    refs = load_split(sim_dataset, 'mini')[:1]
    summary = evaluate(
        'log_replay', refs, maps_root(sim_dataset), out=tmp_path, use_ray=True, ray_address=ray_head, progress=False
    )
    assert summary['num_scenarios'] == 1 and summary['num_failed'] == 0
    assert load_finished(tmp_path, 'log_replay')[refs[0].token]['status'] == 'ok'


def test_a_real_ray_init_on_an_address_that_is_no_cluster_gives_up(monkeypatch):
    """TCP answers, Ray never does: ray.init retries inside; the bound (2 s here) still ends it."""
    import socket

    ray = pytest.importorskip('ray')
    monkeypatch.setattr(runner, 'RAY_CONNECT_TIMEOUT_S', 2.0)
    with socket.create_server(('127.0.0.1', 0)) as silent:
        t0 = time.monotonic()
        with pytest.raises(LiloError, match=r'no answer in 2 s'):
            runner.run_on_ray([], f'127.0.0.1:{silent.getsockname()[1]}', lambda r: None)
        # one of Ray's own GCS attempts (about 30 s in C++) may pass before the signal is seen
        assert time.monotonic() - t0 < 150
    assert not ray.is_initialized()


def test_a_hanging_ray_init_gives_up_after_the_timeout():
    t0 = time.monotonic()
    with pytest.raises(LiloError, match=r'no answer in 0\.3 s'):
        runner._ray_init(HangingRay(), '127.0.0.1:6379', 0.3)
    assert time.monotonic() - t0 < 30  # generous: a busy machine


def test_sigterm_interrupts_a_hanging_ray_init():
    timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGTERM))
    timer.start()
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt), terminate_as_interrupt():
        runner._ray_init(HangingRay(), '127.0.0.1:6379', 600)
    assert time.monotonic() - t0 < 60  # the SIGTERM, not the timeout, ended it
    assert signal.getsignal(signal.SIGTERM) is not signal.default_int_handler


def test_a_drive_cache_through_the_node_graph_is_refused_before_anything_runs(sim_dataset, tmp_path, capsys):
    argv = eval_args(sim_dataset, tmp_path / 'out', 'pdm_closed', '--graph', '--drive-cache', str(tmp_path / 'd'))
    assert lilo_main(argv) == 2
    assert '--drive-cache' in capsys.readouterr().err
    assert not (tmp_path / 'out').exists() and not (tmp_path / 'd').exists()
