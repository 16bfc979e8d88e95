"""Successive halving against the full grid on the same 20-record cluster (cluster 4 of scripts/memory_rare.sh).

Run after scripts/memory_rare_headroom.py: .venv/bin/python scripts/memory_rare_fullgrid.py. It evolves a
copy of the memory (out/rare/full.db, made with SQLite's backup API), so the halving run's cache is reused.
"""

import json
import sqlite3

from lilo_memory.bank import MemoryBank
from lilo_memory.evolve import evolve

src, dst = sqlite3.connect('out/rare/common.db'), sqlite3.connect('out/rare/full.db')
src.backup(dst)
dst.close()
src.close()
bank = MemoryBank.open('out/rare/full.db')
before = bank.count_results()
rep = evolve(bank, 'data/r', grid='default', halving=False, workers=2, clusters=[4])
d = rep['clusters_evolved'][0]
pairs = d['tuning'] * rep['candidates'] + 2 * d['validation']
print(
    json.dumps(
        {
            'best_on_tuning': d['best_on_tuning'],
            'proven': d['proven'],
            'simulated_now': rep['simulated'],
            'cached_before': before,
            'pairs_full_grid': pairs,
            'seconds': d['seconds'],
        }
    )
)
