"""Agents leave the log only at the map edge: every moving vehicle's path outlasts the log or ends at an
edge without successors (before the fix, paths ended at stop lines and their vehicles vanished there)."""

from __future__ import annotations

import numpy as np

from lilo_scenarios.generate import scenario_rng
from lilo_scenarios.paths import extend_path, path_from_edges
from lilo_scenarios.situations import SCENARIO_TYPES, build_situation, simulate_situation
from lilo_scenarios.towns import build_town


def test_extend_path_reaches_the_length_or_the_map_edge():
    net = build_town('lilo-synth-grid')
    rng = np.random.default_rng(3)
    for lane in sorted(e.id for e in net.lanes())[:20]:
        path = path_from_edges(net, [lane])
        longer = extend_path(net, path, path.length + 300.0, rng)
        assert longer.length >= path.length + 300.0 or not net.edges[longer.pieces[-1].edge].successors
        assert longer.edges()[: len(path.edges())] == path.edges()
        # the pieces tile the new line exactly
        assert abs(longer.pieces[-1].s1 - longer.length) < 1e-6


def test_no_vehicle_leaves_the_log_away_from_the_map_edge():
    for i, scenario_type in enumerate(SCENARIO_TYPES):
        hard = i % 2 == 1
        rng = scenario_rng('test14-hard' if hard else 'val14', 5, scenario_type, 0)
        sit = build_situation(scenario_type, rng, hard=hard)
        rollout = simulate_situation(sit)
        for j, veh in enumerate(sit.vehicles[1:], start=1):
            if veh.parked:
                continue
            leaves = rollout.s[j, -1] >= veh.path.length - 0.5
            last = sit.net.edges[veh.path.pieces[-1].edge]
            assert not leaves or not last.successors, (scenario_type, j, last.id, last.kind)
