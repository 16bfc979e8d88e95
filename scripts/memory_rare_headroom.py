"""Evolve the clusters holding rare-type records (default grid, successive halving, 2 workers): first the
20-record host of T (its cost is the issue's figure), measure the headroom recovered on held-out val14 rare
scenarios (1 per type), then the 38-record host of W, N, C, and measure again (query sims are cached).

Run after scripts/memory_rare.sh: .venv/bin/python scripts/memory_rare_headroom.py. The cluster ids (4, 1)
are those that run of memory_rare.sh gave (deterministic on the same data); see docs/memory.md.
"""

import json

from lilo_memory.bank import MemoryBank
from lilo_memory.evolve import evolve
from lilo_memory.measure import measure

RARE = ['waiting_for_pedestrian_to_cross', 'near_multiple_vehicles', 'changing_lane', 'traversing_pickup_dropoff']
bank = MemoryBank.open('out/rare/common.db')
for step, clusters in enumerate([[4], [1]]):
    rep = evolve(bank, 'data/r', grid='default', halving=True, workers=2, clusters=clusters)
    json.dump(rep, open(f'out/rare/evolve_{step}.json', 'w'), indent=1)
    for d in rep['clusters_evolved']:
        print(
            json.dumps(
                {
                    k: d.get(k)
                    for k in (
                        'cluster',
                        'size',
                        'tuning',
                        'validation',
                        'best_on_tuning',
                        'proven',
                        'default_validation_score',
                        'proven_validation_score',
                        'simulated',
                        'seconds',
                    )
                }
            ),
            flush=True,
        )
    print('cache hits', rep['cache_hits'], 'simulated', rep['simulated'], 'sims/min', rep['sims_per_min'], flush=True)
    out = measure(bank, 'data/r', 'val14', RARE, per_type=1, scratch='out/rare/queries.db', grid='default', workers=2)
    json.dump(out, open(f'out/rare/headroom_{step}.json', 'w'), indent=1)
    h = out['headroom']
    print(
        json.dumps({k: h[k] for k in ('queries', 'default', 'memory', 'oracle', 'recovered', 'per_type', 'simulated')}),
        flush=True,
    )
