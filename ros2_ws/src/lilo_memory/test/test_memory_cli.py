"""`lilo memory info|report` on a clustered memory, and the purity measure."""

from __future__ import annotations

import json

import numpy as np

from lilo_common.cli import main
from lilo_memory.bank import Experience, MemoryBank
from lilo_memory.evolve import update_clusters
from lilo_memory.index import unit
from lilo_memory.measure import purity


def test_info_and_report(tmp_path, capsys):
    rng = np.random.default_rng(0)
    centres = unit(rng.standard_normal((3, 8)))
    with MemoryBank.create(tmp_path / 'm.db', 'enc', 8) as bank:
        for i in range(30):
            v = unit(centres[i % 3] + 0.02 * rng.standard_normal(8))
            bank.add(Experience(f't{i}', '', '', '', f'type{i % 3}', 'train', v), 'enc')
        update_clusters(bank)
    assert main(['memory', 'info', '--memory', str(tmp_path / 'm.db'), '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['records'] == 30 and len(info['clusters']) == 3
    assert sum(c['size'] for c in info['clusters']) + info['noise'] == 30, info
    assert all(c['size'] >= 5 and c['proven_behavior'] is None for c in info['clusters'])
    assert main(['memory', 'report', '--memory', str(tmp_path / 'm.db'), '--out', str(tmp_path / 'r')]) == 0
    assert (tmp_path / 'r' / 'clusters.png').stat().st_size > 1000
    table = (tmp_path / 'r' / 'clusters.md').read_text().splitlines()
    assert sorted(line.split(' | ')[0] for line in table if line[2:3].isdigit()) == ['| 0', '| 1', '| 2']
    assert main(['memory', 'info', '--memory', str(tmp_path / 'none.db')]) == 2
    assert 'does not exist' in capsys.readouterr().err


def test_purity_counts_majority_types_and_where_a_type_went():
    labels = np.array([0, 0, 0, 1, 1, -1])
    types = ['a', 'a', 'b', 'b', 'b', 'b']
    p = purity(labels, types, ['a', 'b'])
    assert p['clusters'] == 2 and p['purity'] == 4 / 5
    assert p['types']['b']['own_majority_cluster'] == 2 / 4 and p['types']['b']['noise'] == 1 / 4
    assert p['types']['b']['merged_into'] == {'a': 1}
