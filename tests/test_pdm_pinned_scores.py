"""PDM-Closed's CLS-NR on a fixed set of generated scenarios, pinned to the fourth decimal.

Every speed-up of the planner, the simulator or the metrics must leave these scores exactly as they were
(issue 26): a shortcut that changes a score is wrong. The scenarios are generated here, by this module, so
no other fixture or split selection decides them: val14 seed 0, one per type (what the tests'
``small_dataset`` holds), plus the hard variant of four rare types drawn directly from the learn14-hard
stream (seed 0, index 0, no pool selection).

Pinned: ``pdm_closed``, ``pdm_closed_faithful``, ``pdm_closed:cautious`` and ``pdm_closed:wide_offsets``
(five lateral paths, 25 proposals; its pins were written from the code before issue 26's kernels, like the
others), each through the evaluation runner (one planner per scenario, nothing shared), and the default and
cautious behaviors again through the multi-behavior task of the memory's grid search
(:mod:`lilo_sim_bridge.evaluation.behaviors`), where the behavior-independent work is shared: cautious runs
first, so the default reads what cautious built.

When the generator or a planner change is *meant* to move scores, re-pin with one command and commit the
file with the change that moved them::

    .venv/bin/python tests/test_pdm_pinned_scores.py --repin
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

PINS = Path(__file__).with_name('pdm_pinned_scores.json')
VAL_SEED = 0
HARD_SPLIT = 'learn14-hard'
HARD_TYPES = (
    'changing_lane',
    'near_multiple_vehicles',
    'starting_straight_traffic_light_intersection_traversal',
    'waiting_for_pedestrian_to_cross',
)
PLANNERS = ('pdm_closed', 'pdm_closed_faithful', 'pdm_closed:cautious', 'pdm_closed:wide_offsets')
SHARED = ('cautious', 'default')  # behaviors of one multi-behavior task, in this order
DECIMALS = 4


def generate(root: Path) -> Path:
    """Write the pinned scenarios under ``root`` (a dataset folder: maps, splits/val14, splits/learn14-hard)."""
    from lilo_scenarios.generate import Job, generate_split, run_job

    generate_split('val14', root, per_type=1, seed=VAL_SEED, workers=1)
    db_dir = root / 'splits' / HARD_SPLIT
    db_dir.mkdir(parents=True, exist_ok=True)
    for scenario_type in HARD_TYPES:
        run_job(Job(HARD_SPLIT, VAL_SEED, scenario_type, 0, str(db_dir)))
    return root


def refs_of(root: Path):
    from lilo_common.dataset import load_split

    return [*load_split(root, 'val14'), *load_split(root, HARD_SPLIT)]


def direct_scores(root: Path, planner: str) -> dict[str, float]:
    """CLS-NR (0-100) per log through the evaluation runner's task (a fresh planner per scenario)."""
    from lilo_common.dataset import maps_root
    from lilo_sim_bridge.evaluation.runner import run_task, scenario_task

    out = {}
    for ref in refs_of(root):
        record = run_task(scenario_task(planner, ref, maps_root(root)))
        assert record['status'] == 'ok', f'{planner} on {ref.log_name}: {record.get("reason")}'
        out[ref.log_name] = 100.0 * record['score']
    return out


def shared_scores(root: Path) -> dict[str, dict[str, float]]:
    """CLS-NR (0-100) per behavior preset and log through one multi-behavior task per scenario."""
    from lilo_common.dataset import maps_root
    from lilo_planner.behavior import get_preset
    from lilo_sim_bridge.evaluation.behaviors import behaviors_task, run_behaviors_task

    out: dict[str, dict[str, float]] = {name: {} for name in SHARED}
    behaviors = [get_preset(name) for name in SHARED]
    for ref in refs_of(root):
        results = run_behaviors_task(behaviors_task(ref, maps_root(root), behaviors))
        for name, r in zip(SHARED, results, strict=True):
            assert r['status'] == 'ok', f'{name} on {ref.log_name}: {r.get("reason")}'
            out[name][ref.log_name] = 100.0 * r['score']
    return out


def rounded(scores: dict[str, float]) -> dict[str, float]:
    return {k: round(v, DECIMALS) for k, v in sorted(scores.items())}


@pytest.fixture(scope='module')
def pinned_data(tmp_path_factory):
    return generate(tmp_path_factory.mktemp('pinned'))


@pytest.fixture(scope='module')
def pins():
    return json.loads(PINS.read_text())


def test_the_pinned_set_covers_every_type_and_the_hard_rare_types(pinned_data, pins):
    refs = refs_of(pinned_data)
    assert len(refs) == 14 + len(HARD_TYPES)
    assert set(pins) == set(PLANNERS)
    for planner in PLANNERS:
        assert set(pins[planner]) == {r.log_name for r in refs}, f'{PINS} does not pin {planner} on this set'


@pytest.mark.parametrize('planner', PLANNERS)
def test_each_variant_scores_exactly_as_pinned(pinned_data, pins, planner):
    assert rounded(direct_scores(pinned_data, planner)) == pins[planner]


def test_behaviors_sharing_one_scenario_score_as_each_alone(pinned_data, pins):
    shared = shared_scores(pinned_data)
    assert rounded(shared['default']) == pins['pdm_closed']
    assert rounded(shared['cautious']) == pins['pdm_closed:cautious']


def repin(tmp: Path) -> dict:
    data = generate(tmp)
    return {planner: rounded(direct_scores(data, planner)) for planner in PLANNERS}


if __name__ == '__main__':
    import tempfile

    from lilo_common.atomic import write_text_atomic

    if sys.argv[1:] != ['--repin']:
        raise SystemExit(f'usage: {sys.argv[0]} --repin   (rewrites {PINS.name} from the current code)')
    with tempfile.TemporaryDirectory(prefix='lilo-pins-') as tmp:
        pinned = repin(Path(tmp))
    write_text_atomic(PINS, json.dumps(pinned, indent=1, sort_keys=True) + '\n')
    print(f'wrote {PINS}: ' + ', '.join(f'{p} mean {sum(s.values()) / len(s):.4f}' for p, s in pinned.items()))
