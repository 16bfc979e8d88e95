"""render_scenario draws a scenario (and, optionally, a planner's path over it) to a PNG."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from lilo_common.dataset import load_split, maps_root
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_common.state import AgentType
from lilo_scenarios.render import _COLORS, render_scenario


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


def _standing_vehicles(sc) -> int:
    """Vehicles of iteration 0 whose logged speed stays below 0.05 m/s for the whole log (read independently
    of the renderer, from the velocities rather than the positions)."""
    first = sc.objects_at(0)
    top = {tok: 0.0 for tok, kind in zip(first.track_tokens, first.types) if AgentType(int(kind)) == AgentType.VEHICLE}
    for k in range(sc.num_iterations):
        objs = sc.objects_at(k)
        for tok, v in zip(objs.track_tokens, objs.velocity):
            if tok in top:
                top[tok] = max(top[tok], float(np.hypot(*v)))
    return sum(v < 0.05 for v in top.values())


def _pixels(png, hex_color: str) -> int:
    rgb = np.array([int(hex_color[i : i + 2], 16) / 255 for i in (1, 3, 5)])
    img = plt.imread(png)[..., :3]
    return int(np.all(np.abs(img - rgb) < 0.01, axis=-1).sum())


def test_a_vehicle_standing_all_log_is_drawn_apart_from_the_traffic(small_dataset, tmp_path):
    scenarios = [load_scenario(r, maps_root(small_dataset)) for r in load_split(small_dataset, 'val14')]
    counts = [_standing_vehicles(sc) for sc in scenarios]
    with_standing = next(sc for sc, n in zip(scenarios, counts, strict=True) if n)
    without = next(sc for sc, n in zip(scenarios, counts, strict=True) if not n)
    pale = _COLORS['standing']
    assert _pixels(render_scenario(with_standing, tmp_path / 'a.png'), pale) > 20  # the boxes and the legend's
    assert _pixels(render_scenario(without, tmp_path / 'b.png'), pale) == 0
