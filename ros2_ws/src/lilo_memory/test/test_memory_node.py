"""The memory node on the lockstep host: retrieval per embedding, add-experience, evolve off the callbacks."""

from __future__ import annotations

import json

import numpy as np

from lilo_common.messages import codecs
from lilo_common.messages.typestore import make
from lilo_common.runtime import topics
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_memory.bank import Experience, MemoryBank, SimResult
from lilo_memory.evolve import update_clusters
from lilo_memory.index import unit
from lilo_memory.memory_node import MemoryNode
from lilo_planner.behavior import get_preset

DIM = 8
ENC = 'enc-a'


def _memory(tmp_path):
    rng = np.random.default_rng(0)
    centres = unit(rng.standard_normal((2, DIM)))
    bank = MemoryBank.create(tmp_path / 'm.db', ENC, DIM)
    default = get_preset('default')
    for i in range(20):
        v = unit(centres[i % 2] + 0.02 * rng.standard_normal(DIM))
        token = f'tok{i:03d}'
        bank.add(
            Experience(token, '', '', '', f'type{i % 2}', 'train', v, f'scene {i}'),
            ENC,
            SimResult(token, default, bank.code_version, 'ok', 80.0 + i, {}),
        )
    update_clusters(bank)
    assert len(bank.clusters) == 2
    bank.close()
    return tmp_path / 'm.db', centres


def _embedding(v, token='query', checkpoint=ENC):
    return codecs.embedding_to_msg(codecs.EmbeddingData(token, 1_000_000, v, ['a'], np.ones(1), checkpoint))


def test_memory_node_serves_retrievals_adds_and_evolves(tmp_path):
    path, centres = _memory(tmp_path)
    graph = LockstepGraph()
    seen = []
    graph.tap(lambda topic, msgtype, msg, ns, qos: topic == topics.MEMORY_RETRIEVAL.name and seen.append(msg))
    node = graph.add_node(MemoryNode, {'memory': str(path), 'data_dir': str(tmp_path), 'k': 4, 'grid': 'small'})
    emb = topics.SCENE_EMBEDDING
    graph.publish(emb.name, emb.msgtype, _embedding(centres[0]), emb.qos)
    (msg,) = seen
    expected = node.bank.search(centres[0], 4)
    assert [n.scenario_token for n in msg.neighbors] == [n.scenario_token for n in expected.neighbours]
    assert msg.cluster_id == expected.cluster_id >= 0
    assert msg.neighbors[0].behavior_hash == get_preset('default').value_hash and msg.neighbors[0].score >= 80.0

    graph.publish(emb.name, emb.msgtype, _embedding(centres[0], checkpoint='other'), emb.qos)
    assert len(seen) == 1  # another encoder's embedding is refused, not looked up

    request = make(
        f'{topics.ADD_EXPERIENCE.srvtype}_Request',
        scenario_token='new',
        scenario_type='type0',
        embedding=centres[0].astype(np.float32),
        behavior_name='cautious',
        behavior_parameters_json=json.dumps(get_preset('default').with_values(min_gap=2.5).values()),
        score=97.0,
        metrics_json='{}',
    )
    response = graph.call_service(topics.ADD_EXPERIENCE.name, request)
    assert response.success and response.cluster_id == expected.cluster_id
    again = graph.call_service(topics.ADD_EXPERIENCE.name, request)
    assert not again.success and 'already holds' in again.message
    with MemoryBank.open(path, readonly=True) as reader:
        assert len(reader) == 21 and reader.best_of('new')[1] == 97.0

    trigger = make(f'{topics.EVOLVE_MEMORY.srvtype}_Request')
    assert graph.call_service(topics.EVOLVE_MEMORY.name, trigger).success
    assert node.wait_for_evolve(60)
    graph.spin(max_steady_s=2.0)  # the refresh timer swaps in the evolved clusters
    assert all(c.evolved_members_hash == c.members_hash for c in node.bank.clusters.values())
    assert isinstance(node.last_evolve, dict) and node.last_evolve['simulated'] == 0  # no logs: nothing to drive
    graph.close()
