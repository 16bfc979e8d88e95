"""`lilo data generate|info|render` end to end, determinism, and bad inputs."""

from __future__ import annotations

import hashlib
import json
from collections import Counter
from pathlib import Path

import pytest

from lilo_common.cli import main as lilo_main
from lilo_common.dataset import load_split, maps_root
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_scenarios.generate import generate_split
from lilo_scenarios.situations import SCENARIO_TYPES


def _hashes(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob('*'))
        if p.is_file()
    }


@pytest.fixture(scope='module')
def cli_dataset(tmp_path_factory):
    out = tmp_path_factory.mktemp('cli_dataset')
    assert (
        lilo_main(['data', 'generate', '--split', 'val14', '--per-type', '2', '--out', str(out), '--workers', '2']) == 0
    )
    return out


def test_generate_val14_two_per_type(cli_dataset):
    refs = load_split(cli_dataset, 'val14')
    assert len(refs) == 28
    assert Counter(r.scenario_type for r in refs) == {t: 2 for t in SCENARIO_TYPES}
    assert len({r.token for r in refs}) == 28
    scenario = load_scenario(refs[0], maps_root(cli_dataset))
    assert scenario.num_iterations == 151 and scenario.history_len == 20
    assert scenario.route_roadblock_ids and scenario.mission_goal is not None
    assert (cli_dataset / 'maps' / 'nuplan-maps-v1.0.json').is_file()
    assert not list(cli_dataset.rglob('*.tmp'))


def test_same_seed_gives_identical_files(small_dataset, cli_dataset):
    # Two separate runs (1 worker, per-type 1; 2 workers, per-type 2): the first scenario of each type
    # and the maps are the same files, byte for byte.
    first, second = _hashes(small_dataset), _hashes(cli_dataset)
    assert len(first) == 14 + 2 + 1  # 14 logs, 2 maps, the maps json
    assert all(second[name] == digest for name, digest in first.items())
    assert len(second) == 28 + 2 + 1


def test_other_seed_gives_other_scenarios(small_dataset, tmp_path):
    generate_split('val14', tmp_path, per_type=1, seed=7, workers=1, types=('stopping_with_lead',))
    a = load_split(small_dataset, 'val14', types=['stopping_with_lead'])[0]
    b = load_split(tmp_path, 'val14')[0]
    ea = load_scenario(a, maps_root(small_dataset)).initial_ego_state
    eb = load_scenario(b, maps_root(tmp_path)).initial_ego_state
    assert (ea.x, ea.y, ea.vx) != (eb.x, eb.y, eb.vx)


def test_info_counts_per_split_and_type(cli_dataset, capsys):
    assert lilo_main(['data', 'info', str(cli_dataset), '--json']) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert json.loads(last) == {'val14': {t: 2 for t in sorted(SCENARIO_TYPES)}}


def test_render_from_cli(small_dataset, tmp_path, capsys):
    token = load_split(small_dataset, 'val14', types=['starting_left_turn'])[0].token
    out = tmp_path / 'left.png'
    assert lilo_main(['data', 'render', str(small_dataset), '--scenario', token, '--out', str(out)]) == 0
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_render_below_a_regular_file_is_one_clear_line(small_dataset, tmp_path, capsys):
    token = load_split(small_dataset, 'val14', types=['starting_left_turn'])[0].token
    blocker = tmp_path / 'file'
    blocker.write_text('')
    argv = ['data', 'render', str(small_dataset), '--scenario', token, '--out', str(blocker / 'x.png')]
    assert lilo_main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('lilo data: error: ') and str(blocker) in err[0]


@pytest.mark.parametrize(
    'argv, message',
    [
        (['data', 'info', '{missing}'], 'no such dataset folder'),
        (['data', 'info', '{empty}'], 'not a dataset folder'),
        (
            ['data', 'render', '{data}', '--scenario', '00000000deadbeef', '--out', '{tmp}/x.png'],
            'no scenario with token',
        ),
        (['data', 'render', '{data}', '--scenario', 'not-a-token', '--out', '{tmp}/x.png'], 'token'),
        (['data', 'render', '{data}', '--scenario', '00000000deadbeef', '--out', '{tmp}/x.jpg'], '.png'),
        (['data', 'generate', '--split', 'val14', '--per-type', '0', '--out', '{tmp}/o'], 'at least 1'),
        (['data', 'generate', '--split', 'val14', '--seed', '-1', '--out', '{tmp}/o'], 'non-negative'),
        (['data', 'generate', '--split', 'val14', '--out', '{tmp}/afile'], 'not a folder'),
    ],
)
def test_bad_inputs_exit_nonzero_without_traceback(argv, message, small_dataset, tmp_path, capsys):
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'afile').write_text('x')
    subs = {
        'missing': str(tmp_path / 'missing'),
        'empty': str(tmp_path / 'empty'),
        'data': str(small_dataset),
        'tmp': str(tmp_path),
    }
    argv = [a.format(**subs) for a in argv]
    assert lilo_main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and 'Traceback' not in err


def test_unknown_split_is_rejected(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        lilo_main(['data', 'generate', '--split', 'test14-random', '--out', str(tmp_path)])
    assert exc.value.code != 0
    assert 'invalid choice' in capsys.readouterr().err


def test_regenerating_replaces_the_earlier_logs_of_the_split(tmp_path):
    generate_split('val14', tmp_path, per_type=2, types=('low_magnitude_speed',))
    (tmp_path / 'splits' / 'val14' / 'someone-elses.db').write_bytes(b'')
    generate_split('val14', tmp_path, per_type=1, types=('low_magnitude_speed',))
    names = sorted(p.name for p in (tmp_path / 'splits' / 'val14').iterdir())
    assert names == ['lilo-val14-s0-low_magnitude_speed-00000.db', 'someone-elses.db']


def test_an_interrupted_generate_leaves_a_split_info_calls_incomplete(tmp_path, monkeypatch, capsys):
    from lilo_scenarios import generate

    real, done = generate.run_job, []

    def interrupted(job):
        if done:
            raise KeyboardInterrupt
        done.append(real(job))

    monkeypatch.setattr(generate, 'run_job', interrupted)
    with pytest.raises(KeyboardInterrupt):
        generate_split('val14', tmp_path, per_type=2, types=('low_magnitude_speed',))
    assert len(list((tmp_path / 'splits' / 'val14').glob('*.db'))) == 1
    assert lilo_main(['data', 'info', str(tmp_path)]) == 2
    assert "split 'val14' is incomplete" in capsys.readouterr().err
    monkeypatch.setattr(generate, 'run_job', real)
    generate_split('val14', tmp_path, per_type=2, types=('low_magnitude_speed',))
    assert lilo_main(['data', 'info', str(tmp_path), '--json']) == 0
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1]) == {'val14': {'low_magnitude_speed': 2}}


def _alive_in_group(pgid: int, zombies: bool = False) -> list[int]:
    """Processes of process group ``pgid`` that still run (zombies waiting for a reaper count if ``zombies``)."""
    alive = []
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            fields = stat.read_text().rsplit(')', 1)[1].split()
        except OSError:
            continue  # gone meanwhile
        if int(fields[2]) == pgid and (zombies or fields[0] != 'Z'):
            alive.append(int(stat.parent.name))
    return alive


@pytest.mark.skipif(not Path('/proc/self/stat').exists(), reason='reads process groups from /proc')
def test_sigterm_stops_a_pooled_generate_with_its_workers_and_nothing_written_after(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    from lilo_scenarios.generate import IN_PROGRESS

    split = tmp_path / 'splits' / 'val14'
    cmd = [sys.executable, '-m', 'lilo_common.cli', 'data', 'generate', '--split', 'val14', '--per-type', '6']
    proc = subprocess.Popen(
        [*cmd, '--workers', '2', '--out', str(tmp_path)], stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        give_up = time.monotonic() + 600  # generous: the first logs on a busy machine
        while not list(split.glob('*.db')) and proc.poll() is None and time.monotonic() < give_up:
            time.sleep(0.1)
        assert proc.poll() is None, 'generate finished before it could be stopped'
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        written = sorted(p.name for p in split.glob('*.db'))
        reaped = not _alive_in_group(proc.pid, zombies=True)  # the killed workers, by generate itself
        give_up = time.monotonic() + 30  # workers see their parent gone within PARENT_WATCH_S
        while _alive_in_group(proc.pid) and time.monotonic() < give_up:
            time.sleep(0.1)
        assert not _alive_in_group(proc.pid), 'workers outlived the stopped generate'
    finally:
        if _alive_in_group(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130 and 'lilo data: interrupted' in err, err
    assert reaped, 'the stopped generate left its workers as zombies for init to reap'
    assert sorted(p.name for p in split.glob('*.db')) == written and len(written) < 6 * len(SCENARIO_TYPES)
    assert (split / IN_PROGRESS).exists()  # the split stays marked incomplete


#: A long command whose program also runs a helper thread that is still busy when the signal comes, as the
#: reasoner's thread is while llama.cpp evaluates a prompt (no signal reaches it).
BUSY_HELPER = """
import sys, time
from concurrent.futures import ThreadPoolExecutor
from lilo_common.cli import main
ThreadPoolExecutor(max_workers=1).submit(time.sleep, 600)
sys.argv = ['lilo', *sys.argv[1:]]
sys.exit(main())
"""


def test_an_interrupted_lilo_ends_without_waiting_for_a_busy_helper_thread(tmp_path):
    import signal
    import subprocess
    import sys
    import time

    from lilo_scenarios.generate import IN_PROGRESS

    split = tmp_path / 'splits' / 'val14'
    argv = ['data', 'generate', '--split', 'val14', '--per-type', '6', '--workers', '1', '--out', str(tmp_path)]
    proc = subprocess.Popen([sys.executable, '-c', BUSY_HELPER, *argv], stderr=subprocess.PIPE, text=True)
    try:
        give_up = time.monotonic() + 600  # generous: the imports on a busy machine
        while not (split / IN_PROGRESS).exists() and proc.poll() is None and time.monotonic() < give_up:
            time.sleep(0.1)
        assert proc.poll() is None, 'generate finished before it could be stopped'
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=120)  # the helper would hold it for 600 s
    finally:
        proc.kill()
    assert proc.returncode == 130 and 'lilo data: interrupted' in err, err
