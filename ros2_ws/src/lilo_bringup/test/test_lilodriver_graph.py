"""LiloDriver through the six nodes (lockstep host) equals the direct run: same decisions, same drive, same score.

``test_graph_equals_direct``: a memory of default-driven records, so the reasoner keeps the default and the
whole closed loop must match. ``test_graph_decides_on_whole_neighbours``: train right turns also driven with
the small grid's generated behaviors (real simulations), so the val14 right turn's neighbours won with
``small-01`` — no preset — by a gain over the default, and its cluster proved nothing yet: the memory vote is
decided by the neighbours' winners, which the graph's reasoner sees only because MemoryRetrieval carries them
whole (run in lockstep, so the reasoner node gets the lockstep deadline too). In both a decision on a tick's scene
drives that tick on (the graph's planner waits on a decision frame for the reasoner's command from it), so the
drives match tick for tick.
"""

from __future__ import annotations

from lilo_common.dataset import load_split, maps_root
from lilo_planner.behavior import load_presets
from lilo_sim_bridge.evaluation.results import load_finished
from lilo_sim_bridge.evaluation.runner import evaluate

TYPE = 'following_lane_with_lead'
TURN = 'starting_right_turn'


def _runs(small_dataset, tmp_path, memory, scenario_type, **options):
    """The direct and the graph run's result of the val14 ``scenario_type`` (memory_vote reasoner; ``options``:
    more LiloDriver options, as lockstep)."""
    refs = load_split(small_dataset, 'val14', types=[scenario_type])
    runs = {}
    for graph in (False, True):
        out = tmp_path / f'graph{int(graph)}'
        evaluate(
            'lilodriver',
            refs,
            maps_root(small_dataset),
            workers=1,
            out=out,
            progress=False,
            graph=graph,
            planner_options={'memory': str(memory), 'reasoner': 'memory_vote', **options},
        )
        runs[graph] = load_finished(out, 'lilodriver')[refs[0].token]
    return runs[False], runs[True]


def _decisions(run) -> list[dict]:
    """What a decision record holds besides timings: neighbours (with both scores) and candidates included."""
    keys = ('time_s', 'behavior', 'parameters', 'rationale', 'backend', 'cluster_id', 'candidates', 'neighbours')
    return [{k: d[k] for k in keys} for d in run['decisions']]


def test_graph_equals_direct(small_dataset, tmp_path):
    from lilo_encoder.checkpoint import default_checkpoint_path
    from lilo_memory.operations import add_from_dataset, init_memory
    from lilo_scenarios.generate import generate_split

    learn = tmp_path / 'learn'
    generate_split('train', learn, per_type=2, seed=0, workers=1, types=(TYPE,))
    memory = tmp_path / 'memory.db'
    with init_memory(memory, default_checkpoint_path()) as bank:
        add_from_dataset(bank, learn, 'train')
    direct, nodes = _runs(small_dataset, tmp_path, memory, TYPE)
    assert direct['status'] == nodes['status'] == 'ok'
    assert nodes['score'] == direct['score'] and nodes['ego_path'] == direct['ego_path']
    assert _decisions(nodes) == _decisions(direct)


def test_graph_decides_on_whole_neighbours(small_dataset, tmp_path):
    from lilo_encoder.checkpoint import default_checkpoint_path
    from lilo_memory.evolve import CachedSimulator
    from lilo_memory.grid import load_grid
    from lilo_memory.operations import add_from_dataset, init_memory
    from lilo_scenarios.generate import generate_split

    learn = tmp_path / 'learn'
    generate_split('train', learn, per_type=3, seed=0, workers=1, types=(TURN,))
    memory = tmp_path / 'memory.db'
    with init_memory(memory, default_checkpoint_path()) as bank:
        add_from_dataset(bank, learn, 'train')
        CachedSimulator(bank, str(learn)).scores(list(load_grid('small').candidates[1:]), list(bank.tokens))
    # in lockstep (the reasoner node waits for its backend as the direct run does), recorded with each result
    direct, nodes = _runs(small_dataset, tmp_path, memory, TURN, lockstep=True)
    assert direct['planner_options']['lockstep'] is True and nodes['planner_options'] == direct['planner_options']
    first = direct['decisions'][0]
    assert first['proven_behavior'] is None and first['cluster_id'] >= 0
    winners = [n for n in first['neighbours'] if n['best_score'] > n['default_score']]
    assert winners and first['behavior'] == winners[0]['best_behavior']
    assert first['behavior'].split('@')[0] not in load_presets()
    assert direct['status'] == nodes['status'] == 'ok'
    assert nodes['score'] == direct['score'] and nodes['ego_path'] == direct['ego_path']
    assert _decisions(nodes) == _decisions(direct)
