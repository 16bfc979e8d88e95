"""atomic.py: fsync before the rename, stale temp files of dead writers removed, live writers' kept;
cli.py: an OSError becomes one clear line, exit status 2."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from lilo_common import atomic, cli
from lilo_common.atomic import atomic_path, remove_stale_temps, write_text_atomic


def test_atomic_write_fsyncs_the_file_before_the_rename(tmp_path, monkeypatch):
    events = []
    real_fsync, real_replace = os.fsync, os.replace
    monkeypatch.setattr(atomic.os, 'fsync', lambda fd: (events.append('fsync'), real_fsync(fd)))
    monkeypatch.setattr(atomic.os, 'replace', lambda a, b: (events.append('replace'), real_replace(a, b)))
    write_text_atomic(tmp_path / 'a.json', '{}')
    assert events[:2] == ['fsync', 'replace'] and events.count('fsync') == 2  # the file, then the folder
    assert (tmp_path / 'a.json').read_text() == '{}'


def test_failed_block_leaves_no_temp_and_keeps_the_old_file(tmp_path):
    target = tmp_path / 'r.json'
    target.write_text('old')
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text('half')
        raise RuntimeError('crash')
    assert target.read_text() == 'old' and list(tmp_path.iterdir()) == [target]


def test_stale_temps_of_dead_writers_are_removed_live_ones_kept(tmp_path):
    dead = subprocess.run([sys.executable, '-c', 'import os; print(os.getpid())'], capture_output=True, text=True)
    dead_pid = int(dead.stdout)
    stale = tmp_path / f'.x.json.{dead_pid}-0123abcd.tmp.json'
    live = tmp_path / f'.y.json.{os.getpid()}-0123abcd.tmp.json'
    other = tmp_path / '.hidden'
    for p in (stale, live, other):
        p.write_text('')
    (tmp_path / 'sub').mkdir()
    deep = tmp_path / 'sub' / f'.z.db.{dead_pid}-89abcdef.tmp.db'
    deep.write_text('')
    assert remove_stale_temps(tmp_path) == [stale]
    assert live.exists() and other.exists() and deep.exists()
    assert remove_stale_temps(tmp_path, recursive=True) == [deep]
    assert remove_stale_temps(tmp_path / 'missing') == []


def test_cli_turns_an_oserror_into_one_line(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / 'file'
    blocker.write_text('')

    def fake_parser():
        import argparse

        p = argparse.ArgumentParser(prog='lilo')
        sub = p.add_subparsers(dest='command')
        w = sub.add_parser('write')
        w.set_defaults(func=lambda args: write_text_atomic(blocker / 'out' / 'x.json', '{}'))
        return p

    monkeypatch.setattr(cli, 'build_parser', fake_parser)
    assert cli.main(['write']) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith('lilo write: error: ') and str(blocker) in err[0]
    assert 'Not a directory' in err[0] or 'exists' in err[0]
