"""render_scenario draws a scenario (and, optionally, a planner's path over it) to a PNG."""

from __future__ import annotations

import numpy as np

from lilo_common.dataset import load_split, maps_root
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_scenarios.render import render_scenario


def test_render_with_and_without_a_planner_path(small_dataset, tmp_path):
    ref = load_split(small_dataset, 'val14', types=['waiting_for_pedestrian_to_cross'])[0]
    sc = load_scenario(ref, maps_root(small_dataset))
    plain = render_scenario(sc, tmp_path / 'plain.png')
    path = np.array([[s.x + 1.0, s.y + 1.0] for s in sc.expert_trajectory])
    with_path = render_scenario(sc, tmp_path / 'planner.png', planner_path=path)
    for png in (plain, with_path):
        data = png.read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and 10_000 < len(data) < 400_000
    assert plain.read_bytes() != with_path.read_bytes()
    assert not list(tmp_path.glob('.*.tmp.png'))
