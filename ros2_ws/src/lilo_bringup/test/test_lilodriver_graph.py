"""LiloDriver through the six nodes (lockstep host) equals the direct run: same score, same decisions."""

from __future__ import annotations

from lilo_common.dataset import load_split, maps_root
from lilo_sim_bridge.evaluation.results import load_finished
from lilo_sim_bridge.evaluation.runner import evaluate

TYPE = 'following_lane_with_lead'


def test_graph_equals_direct(small_dataset, tmp_path):
    from lilo_encoder.checkpoint import default_checkpoint_path
    from lilo_memory.operations import add_from_dataset, init_memory
    from lilo_scenarios.generate import generate_split

    learn = tmp_path / 'learn'
    generate_split('train', learn, per_type=2, seed=0, workers=1, types=(TYPE,))
    memory = tmp_path / 'memory.db'
    with init_memory(memory, default_checkpoint_path()) as bank:
        add_from_dataset(bank, learn, 'train')
    refs = load_split(small_dataset, 'val14', types=[TYPE])
    options = {'memory': str(memory), 'reasoner': 'memory_vote'}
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
            planner_options=options,
        )
        runs[graph] = load_finished(out, 'lilodriver')[refs[0].token]
    direct, nodes = runs[False], runs[True]
    assert direct['status'] == nodes['status'] == 'ok'
    assert nodes['score'] == direct['score'] and nodes['ego_path'] == direct['ego_path']
    keys = ('time_s', 'behavior', 'rationale', 'backend', 'cluster_id', 'candidates')
    assert [{k: d[k] for k in keys} for d in nodes['decisions']] == [
        {k: d[k] for k in keys} for d in direct['decisions']
    ]
    assert [n['token'] for n in nodes['decisions'][0]['neighbours']] == [
        n['token'] for n in direct['decisions'][0]['neighbours']
    ]
