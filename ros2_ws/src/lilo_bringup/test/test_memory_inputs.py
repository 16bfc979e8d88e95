"""A missing, corrupt or mismatched ``--memory`` is one clear error before anything runs: graph_runner (which
scripts/bringup.sh runs in process) and ``lilo eval --planner lilodriver``; ``--checkpoint`` beside a memory
is honoured when it is the memory's encoder and refused naming both when it is not."""

from __future__ import annotations

import shutil

import pytest

from lilo_bringup import graph_runner
from lilo_common.cli import main as lilo_main
from lilo_common.errors import DataError


@pytest.fixture(scope='module')
def memory(tmp_path_factory):
    """An empty memory bank bound to the packaged encoder (no record needed to open it)."""
    from lilo_encoder.checkpoint import default_checkpoint_path
    from lilo_memory.operations import init_memory

    path = tmp_path_factory.mktemp('memory') / 'memory.db'
    init_memory(path, default_checkpoint_path()).close()
    return path


@pytest.fixture
def bad_memories(tmp_path):
    junk = tmp_path / 'junk.db'
    junk.write_bytes(bytes(range(256)) * 64)
    return {'missing': tmp_path / 'nope.db', 'random bytes': junk}


def test_graph_runner_refuses_a_missing_or_corrupt_memory_in_one_line(small_dataset, bad_memories, capsys):
    for what, path in bad_memories.items():
        rc = graph_runner.main(['--data', str(small_dataset), '--split', 'val14', '--memory', str(path)])
        err = capsys.readouterr().err
        assert rc == 2, what
        assert err.startswith('graph_runner: error: ') and str(path) in err and 'Traceback' not in err, err


def test_eval_with_a_missing_or_corrupt_memory_fails_before_any_scenario(small_dataset, bad_memories, tmp_path, capsys):
    for what, path in bad_memories.items():
        out = tmp_path / what.replace(' ', '_')
        argv = ['eval', '--planner', 'lilodriver', '--memory', str(path), '--reasoner', 'memory_vote']
        rc = lilo_main([*argv, '--data', str(small_dataset), '--split', 'val14', '--out', str(out), '--workers', '1'])
        err = capsys.readouterr().err
        assert rc == 2 and 'lilo eval: error: ' in err and str(path) in err, (what, err)
        assert not list(out.glob('scenarios/*/*.json'))  # no scenario was run to fail


def test_graph_runner_honours_the_memorys_encoder_as_checkpoint_and_refuses_another(memory, tmp_path):
    from lilo_encoder.checkpoint import default_checkpoint_path

    copy = tmp_path / 'same_encoder.pt'
    shutil.copyfile(default_checkpoint_path(), copy)
    overrides = graph_runner.lilodriver_overrides(str(memory), checkpoint=str(copy))
    assert overrides['encoder_node']['checkpoint'] == str(copy)
    other = tmp_path / 'other_encoder.pt'
    other.write_bytes(copy.read_bytes() + b'\0')
    with pytest.raises(DataError, match=rf'--checkpoint {other} is not the encoder of memory {memory}'):
        graph_runner.lilodriver_overrides(str(memory), checkpoint=str(other))


def test_graph_runner_refuses_a_checkpoint_that_is_not_the_memorys_encoder(small_dataset, memory, tmp_path, capsys):
    other = tmp_path / 'other_encoder.pt'
    other.write_bytes(b'not the memory encoder')
    argv = ['--data', str(small_dataset), '--split', 'val14', '--memory', str(memory), '--checkpoint', str(other)]
    assert graph_runner.main(argv) == 2
    assert 'is not the encoder of memory' in capsys.readouterr().err


def test_eval_with_a_memory_whose_encoder_is_gone_fails_before_any_scenario(small_dataset, tmp_path, capsys):
    from lilo_encoder.checkpoint import default_checkpoint_path
    from lilo_memory.operations import init_memory

    encoder = tmp_path / 'encoder.pt'
    shutil.copyfile(default_checkpoint_path(), encoder)
    init_memory(tmp_path / 'memory.db', encoder).close()
    encoder.unlink()
    argv = ['eval', '--planner', 'lilodriver', '--memory', str(tmp_path / 'memory.db'), '--reasoner', 'memory_vote']
    out = tmp_path / 'out'
    rc = lilo_main([*argv, '--data', str(small_dataset), '--split', 'val14', '--out', str(out), '--workers', '1'])
    err = capsys.readouterr().err
    assert rc == 2 and f'encoder checkpoint {encoder} of memory' in err and 'does not exist' in err, err
    assert not list(out.glob('scenarios/*/*.json'))
