"""Draw one test14-hard scenario of each long-tail ingredient for docs/situations.md.

Usage: .venv/bin/python scripts/situation_pictures.py [OUT_DIR [NAME ...]] (default docs/img/situations,
every ingredient; NAME: only these). For each
ingredient it walks the scenarios of one type (test14-hard stream, seed 0, index 0, 1, ...) until an
accepted draw holds the ingredient, writes its log into a temporary dataset and renders it with the
scene renderer (``lilo data render``).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

from lilo_common.dataset import maps_root
from lilo_common.nuplan_db.scenario_builder import discover_scenarios, load_scenario
from lilo_common.nuplan_db.writer import write_log
from lilo_scenarios.generate import Job, accepted_draw, write_maps
from lilo_scenarios.log_builder import build_log
from lilo_scenarios.render import render_scenario

#: ingredient -> (scenario type it is drawn in, caption)
INGREDIENTS = {
    'unprotected_left': ('starting_left_turn', 'unprotected left turn, permissive phase, oncoming column'),
    'red_light_runner': ('starting_straight_traffic_light_intersection_traversal', 'a red-light runner'),
    'jaywalker': ('following_lane_with_lead', 'a jaywalker stepping out from behind a parked van or bus'),
    'kerb_lingerer': ('waiting_for_pedestrian_to_cross', 'a walker lingering at the kerb'),
    'cyclist_in_lane': ('following_lane_with_lead', 'a cyclist riding in the lane ahead'),
    'cyclist_kerb': ('low_magnitude_speed', 'a cyclist on the kerb side'),
    'close_cut_in': ('near_multiple_vehicles', 'a cut-in closer than 10 m'),
    'hard_braking_lead': ('stopping_with_lead', 'a lead braking at more than 4 m/s^2'),
    'stop_and_go': ('following_lane_with_lead', 'a stop-and-go wave through the lead'),
    'double_parked': ('changing_lane', 'a double-parked car with cones behind it'),
    'blocked_lane': ('changing_lane', 'a lane change under way past a broken-down car'),
    'crawler': ('changing_lane', 'a lane change under way out from behind a crawling car'),
    'standing_long_vehicle': ('behind_long_vehicle', 'a bus standing off-centre in the own lane for good'),
}


def main(out_dir: Path, names=()) -> None:
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp)
        write_maps(data)
        db_dir = data / 'splits' / 'test14-hard'
        db_dir.mkdir(parents=True)
        for name, (scenario_type, caption) in INGREDIENTS.items():
            if names and name not in names:
                continue
            for index in range(60):
                job = Job('test14-hard', 0, scenario_type, index, str(db_dir))
                sit, rollout = accepted_draw(job)
                if name in sit.long_tail:
                    break
            else:
                print(f'{name}: not found in 60 draws')
                continue
            path = write_log(build_log(sit, rollout, job.log_name), db_dir / f'{job.log_name}.db')
            ref = discover_scenarios([path])[0]
            png = render_scenario(load_scenario(ref, maps_root(data)), out_dir / f'{name}.png', title=caption)
            print(f'{name}: {job.log_name} -> {png} ({png.stat().st_size // 1024} KiB)')


if __name__ == '__main__':
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path('docs/img/situations'), tuple(sys.argv[2:]))
