"""The six-node graph's wiring, from the node table (lilo_bringup/nodes.py): each node's endpoints as its
issue specifies them. The memory and reasoner nodes are checked as soon as their modules exist (they are
being written in their packages); the others always."""

import pytest

from lilo_bringup.nodes import NODES, SIM_BRIDGE, default_nodes, node
from lilo_common.runtime import topics
from lilo_common.runtime.lockstep import LockstepGraph

FRAMES = {topics.EGO_STATE.name, topics.TRACKED_OBJECTS.name, topics.TRAFFIC_LIGHTS.name}
READY = topics.READY.name
#: node key -> (must publish, must subscribe, must serve)
WIRING = {
    'perception': (
        {topics.SCENE_TENSORS.name, topics.MOTION_DESCRIPTION.name, READY},
        FRAMES | {topics.ROUTE.name, topics.MAP.name},
        set(),
    ),
    'encoder': ({topics.SCENE_EMBEDDING.name, READY}, {topics.SCENE_TENSORS.name, topics.ROUTE.name}, set()),
    'memory': (
        {topics.MEMORY_RETRIEVAL.name, READY},
        {topics.SCENE_EMBEDDING.name, topics.ROUTE.name},
        {topics.ADD_EXPERIENCE.name, topics.EVOLVE_MEMORY.name},
    ),
    'reasoner': (
        {topics.BEHAVIOR_COMMAND.name, READY},
        {topics.MOTION_DESCRIPTION.name, topics.MEMORY_RETRIEVAL.name, topics.ROUTE.name},
        set(),
    ),
    'planner': (
        {topics.TRAJECTORY.name, topics.ACTIVE_BEHAVIOR.name, READY},
        FRAMES | {topics.ROUTE.name, topics.MAP.name, topics.BEHAVIOR_COMMAND.name},
        set(),
    ),
    'viz': ({topics.TF.name, topics.SCENE_MARKERS.name, topics.MAP_MARKERS.name}, {topics.TRAJECTORY.name}, set()),
}


def test_the_table_holds_six_graph_nodes_in_data_flow_order():
    keys = [n.key for n in NODES if not n.optional]
    assert [SIM_BRIDGE.key, *keys] == ['sim_bridge', 'perception', 'encoder', 'memory', 'reasoner', 'planner']
    assert set(WIRING) == {n.key for n in NODES}
    assert {'perception', 'encoder', 'planner'} <= set(default_nodes())
    # whom sim_bridge waits for: every node of the graph but the display (each is up before the first scenario
    # and acknowledges each one), and how many frame-stream subscriptions it needs
    assert [n.key for n in NODES if n.acknowledges] == keys[:5] and not node('viz').acknowledges
    assert [n.key for n in NODES if n.frame_subscriber] == ['perception', 'planner']


@pytest.mark.parametrize('key', list(WIRING))
def test_each_node_has_the_endpoints_its_issue_specifies(key, tmp_path):
    entry = node(key)
    if not entry.available:
        pytest.skip(f'{entry.module} is not written yet (its package brings it)')
    overrides = {}
    if key == 'encoder':
        from lilo_bringup.regression_bags import seeded_checkpoint

        overrides = {'checkpoint': str(seeded_checkpoint(tmp_path / 'seeded.pt'))}
    if key == 'memory':  # the node serves a memory file (an empty one here)
        from lilo_memory.bank import MemoryBank

        MemoryBank.create(tmp_path / 'memory.db', encoder_hash='test', dim=8).close()
        overrides = {'memory': str(tmp_path / 'memory.db')}
    graph = LockstepGraph()
    cls = entry.load()
    assert (cls.NAME, cls.PACKAGE) == (entry.executable, entry.package)
    graph.add_node(cls, overrides)
    got = graph.endpoints(cls.NAME)
    publishes, subscribes, serves = WIRING[key]
    assert publishes <= got['publishes'], publishes - got['publishes']
    assert subscribes <= got['subscribes'], subscribes - got['subscribes']
    assert serves <= got['services'], serves - got['services']


def test_sim_bridge_wiring(small_dataset):
    graph = LockstepGraph()
    graph.add_node(
        SIM_BRIDGE.load(),
        {'data_dir': str(small_dataset), 'split': 'val14', 'wait_for_nodes': '', 'min_subscriptions': 0},
    )
    got = graph.endpoints(SIM_BRIDGE.executable)
    assert (
        FRAMES | {topics.CLOCK.name, topics.ROUTE.name, topics.MAP.name, topics.SCENARIO_RESULT.name}
        <= got['publishes']
    )
    assert {topics.TRAJECTORY.name, READY} <= got['subscribes'] and got['services'] == {topics.NEXT_SCENARIO.name}
