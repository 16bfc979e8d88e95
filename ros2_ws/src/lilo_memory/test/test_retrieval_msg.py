"""The retrieval codec pair: a bank's Retrieval survives the MemoryRetrieval message exactly (grid-made
winners, gains, descriptions, the proven behavior), and a malformed message is a DataError naming it."""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import replace

import numpy as np
import pytest

from lilo_common.errors import DataError
from lilo_common.messages import codecs
from lilo_common.messages.fuzz import mutate
from lilo_common.messages.typestore import deserialize, serialize
from lilo_memory.bank import Experience, MemoryBank, SimResult
from lilo_memory.config import MemoryConfig
from lilo_memory.evolve import update_clusters
from lilo_memory.grid import load_grid
from lilo_memory.index import unit
from lilo_memory.retrieval import IMPROVEMENT_MARGIN
from lilo_memory.retrieval_msg import msg_to_retrieval, retrieval_to_msg
from lilo_planner.behavior import get_preset, load_presets

DIM = 8
ENC = 'enc-a'
TIME_US = 1_622_548_800_000_000


@pytest.fixture
def bank(tmp_path):
    """Two clusters of ten records, each driven with the default; every other record's best is the small
    grid's first generated behavior (not a preset), and one cluster proved it."""
    rng = np.random.default_rng(0)
    centres = unit(rng.standard_normal((2, DIM)))
    grown = load_grid('small').candidates[1]
    b = MemoryBank.create(tmp_path / 'm.db', ENC, DIM)
    default = get_preset('default')
    for i in range(20):
        token = f'tok{i:03d}'
        v = unit(centres[i % 2] + 0.02 * rng.standard_normal(DIM))
        b.add(
            Experience(token, '', '', '', f'type{i % 2}', 'train', v, f'ego at {i}.0 m/s behind a lead'),
            ENC,
            SimResult(token, default, b.code_version, 'ok', 80.0 + i / 4, {}),
        )
        if i % 4 < 2:
            b.put_results([SimResult(token, grown, b.code_version, 'ok', 85.0 + i / 3, {})])
    update_clusters(b)
    cid = int(b.labels[0])
    b.save_cluster_decision(replace(b.clusters[cid], proven=grown, proven_gain=4.25))
    yield b, centres, grown
    b.close()


def _wire(msg):
    return deserialize(serialize(msg, codecs.MEMORY_RETRIEVAL), codecs.MEMORY_RETRIEVAL)


def test_a_bank_retrieval_survives_the_message_exactly(bank):
    b, centres, grown = bank
    r = b.search(centres[0], 6)
    # what the old message lost: a winner that is no preset, a gain over the default, the descriptions
    assert r.proven_behavior == grown and r.cluster_id >= 0 and r.proven_gain == 4.25
    assert any(n.best_behavior == grown and n.best_score > n.default_score for n in r.neighbours)
    assert grown.name not in load_presets() and all(n.description for n in r.neighbours)
    # the evidence: the grown behavior beat the default on the records that tried it (half of the memory's 20,
    # all among the 32 nearest)
    assert [e.behavior for e in r.evidence] == [grown, get_preset('default')] and r.evidence[0].support == 10
    msg = _wire(retrieval_to_msg(r, 'query', TIME_US))
    assert msg.scenario_token == 'query' and codecs.stamp_us(msg) == TIME_US
    assert msg_to_retrieval(msg) == r
    empty = b.search(centres[1], 3)
    assert empty.proven_behavior is None and msg_to_retrieval(_wire(retrieval_to_msg(empty, 'q', 0))) == empty


def test_the_retrieval_carries_the_margin_of_the_memory_that_found_it(tmp_path):
    # a memory configured with its own acceptance margin: its readers (vote, candidates, examples) judge a
    # neighbour's win by that margin, not the default one, on either side of the message
    b = MemoryBank.create(tmp_path / 'strict.db', ENC, DIM, MemoryConfig(margin=4.0))
    v = unit(np.ones(DIM))
    b.add(Experience('tok', '', '', '', 'type0', 'train', v, ''), ENC)
    r = b.search(v, 1)
    assert r.margin == 4.0 != IMPROVEMENT_MARGIN
    assert msg_to_retrieval(_wire(retrieval_to_msg(r, 'q', 0))).margin == 4.0
    msg = retrieval_to_msg(r, 'q', 0)
    for bad in (-1.0, math.nan, math.inf):
        msg.improvement_margin = bad
        with pytest.raises(DataError, match=r'MemoryRetrieval: improvement_margin must be a finite number'):
            msg_to_retrieval(msg)
    b.close()


def test_unsimulated_scores_travel_as_nan(bank):
    b, centres, _ = bank
    r = b.search(centres[0], 2)
    n = replace(r.neighbours[0], best_score=math.nan, default_score=math.nan)
    back = msg_to_retrieval(_wire(retrieval_to_msg(replace(r, neighbours=(n,)), 'q', 0)))
    assert math.isnan(back.neighbours[0].best_score) and math.isnan(back.neighbours[0].default_score)


def test_a_malformed_or_tampered_behavior_is_a_data_error_naming_the_message(bank):
    b, centres, _ = bank
    msg = retrieval_to_msg(b.search(centres[0], 3), 'query', TIME_US)
    msg.neighbors[1].behavior_parameters_json = '{"min_gap": 2.0'
    with pytest.raises(DataError, match=r'lilo_msgs/msg/MemoryRetrieval neighbour 1 .*parameters_json is not JSON'):
        msg_to_retrieval(msg)
    msg = retrieval_to_msg(b.search(centres[0], 3), 'query', TIME_US)
    values = json.loads(msg.neighbors[0].behavior_parameters_json)
    msg.neighbors[0].behavior_parameters_json = json.dumps({**values, 'min_gap': 9.5})
    with pytest.raises(DataError, match=r'MemoryRetrieval neighbour 0 .*hash to'):
        msg_to_retrieval(msg)
    msg = retrieval_to_msg(b.search(centres[0], 3), 'query', TIME_US)
    msg.proven_behavior.parameters_json = '[1, 2]'
    with pytest.raises(DataError, match=r'MemoryRetrieval proven_behavior: .*must be a JSON object'):
        msg_to_retrieval(msg)
    msg = retrieval_to_msg(b.search(centres[0], 3), 'query', TIME_US)
    msg.evidence_support = msg.evidence_support[:1]
    with pytest.raises(DataError, match=r'MemoryRetrieval: evidence_behaviors, .* differ in length \(2, 2, 2, 1\)'):
        msg_to_retrieval(msg)
    msg = retrieval_to_msg(b.search(centres[0], 3), 'query', TIME_US)
    msg.evidence_gains[0] = math.inf
    with pytest.raises(DataError, match=r'MemoryRetrieval: evidence gains must be finite'):
        msg_to_retrieval(msg)
    msg = retrieval_to_msg(b.search(centres[0], 3), 'query', TIME_US)
    msg.neighbors[2].distance = float('nan')
    with pytest.raises(DataError, match=r'neighbour 2 .*distance'):
        msg_to_retrieval(msg)


def test_mutated_retrievals_raise_only_data_error(bank):
    # the full decoder, behavior validation included (lilo bench fuzz covers the lilo_common part)
    b, centres, _ = bank
    raw = serialize(retrieval_to_msg(b.search(centres[0], 4), 'query', TIME_US), codecs.MEMORY_RETRIEVAL)
    rng = np.random.default_rng(3)
    counts = Counter()
    for _ in range(500):
        try:
            msg_to_retrieval(deserialize(mutate(raw, rng), codecs.MEMORY_RETRIEVAL))
            counts['ok'] += 1
        except DataError:
            counts['DataError'] += 1
    assert counts['ok'] + counts['DataError'] == 500 and counts['DataError'] > 50, counts
