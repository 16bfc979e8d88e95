"""The behavior grid and the search strategies over it."""

from __future__ import annotations

import numpy as np
import pytest

from lilo_common.errors import ConfigError
from lilo_memory.grid import full_search, load_grid, successive_halving
from lilo_planner.behavior import get_preset


def test_packaged_grids_start_with_the_default_and_vary_the_paper_parameters():
    grid = load_grid('default')
    assert len(grid) == 24 and grid.candidates[0] == get_preset('default')
    assert len({b.value_hash for b in grid.candidates}) == 24
    for field in ('lateral_offsets', 'min_gap', 'accel_max', 'decel_max', 'ttc_brake_time', 'headway_time'):
        assert len({getattr(b, field) for b in grid.candidates}) > 1, field
    assert load_grid('default') == grid  # seeded: the same candidates every time


def test_bad_grid_files_are_refused(tmp_path):
    with pytest.raises(ConfigError, match='no grid'):
        load_grid('nope')
    bad = tmp_path / 'g.yaml'
    bad.write_text('axes: {min_gap: [0.5]}\nsamples: 3\n')
    with pytest.raises(ConfigError, match='unknown grid key'):
        load_grid(str(bad))
    bad.write_text('axes: {min_gap: [99.0]}\n')
    with pytest.raises(ConfigError, match='outside'):
        load_grid(str(bad))


def test_successive_halving_finds_the_full_grid_best_with_fewer_evaluations():
    grid = load_grid('default')
    rng = np.random.default_rng(0)
    quality = {b.value_hash: rng.uniform(50, 90) for b in grid.candidates}
    noise = {(t, b.value_hash): rng.normal(0, 3) for t in range(16) for b in grid.candidates}
    calls = {'full': set(), 'halving': set()}

    def scorer(kind):
        def score(behaviors, tokens):
            calls[kind].update((t, b.value_hash) for t in tokens for b in behaviors)
            return {
                b.value_hash: float(np.mean([quality[b.value_hash] + noise[t, b.value_hash] for t in tokens]))
                for b in behaviors
            }

        return score

    tokens = list(range(16))
    best_full, _ = full_search(grid.candidates, tokens, scorer('full'))
    best_half, _ = successive_halving(grid.candidates, tokens, scorer('halving'), start=2, keep=0.5)
    assert best_half == best_full
    assert len(calls['halving']) < 0.4 * len(calls['full'])
