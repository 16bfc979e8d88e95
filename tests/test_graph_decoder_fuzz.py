"""Every message decoder raises only DataError on malformed input: 2,000 seeded mutations per message type,
plus the cases found by hand (int8 overflow of an object type, an unknown traffic-light status, NaN poses,
a memory neighbour's garbled behavior JSON or infinite score, a truncated buffer)."""

import numpy as np
import pytest

from lilo_common.errors import DataError
from lilo_common.messages import codecs
from lilo_common.messages.fuzz import fuzz, sample_messages
from lilo_common.messages.typestore import serialize


def test_two_thousand_mutations_per_type_raise_only_data_error():
    counts = fuzz(2000, seed=14)
    assert set(counts) == set(codecs.DECODERS)
    for typename, per in counts.items():
        assert set(per) == {'ok', 'DataError'}, (typename, per)
        assert per['ok'] + per['DataError'] == 2000 and per['DataError'] > 200, (typename, per)


def test_samples_decode_and_every_decoder_is_registered():
    for typename, msg in sample_messages().items():
        codecs.decode(serialize(msg, typename), typename)


@pytest.mark.parametrize(
    ('typename', 'edit', 'why'),
    [
        (codecs.TRACKED_OBJECTS, lambda m: setattr(m.objects[0], 'type', 200), 'tracked object type out of range'),
        (codecs.TRAFFIC_LIGHTS, lambda m: setattr(m.states[0], 'status', 7), 'traffic light status 7'),
        (codecs.EGO_STATE, lambda m: setattr(m, 'x', float('nan')), 'ego state holds NaN'),
        (codecs.TRACKED_OBJECTS, lambda m: setattr(m.objects[1].pose, 'y', float('inf')), 'pose holds NaN'),
        (codecs.SCENE_EMBEDDING, lambda m: setattr(m, 'class_names', ['x']), '2 class probabilities for 1'),
        (codecs.SCENE_TENSORS, lambda m: setattr(m.tensors[0], 'shape', np.array([4, 4], np.uint32)), 'values for'),
        (
            codecs.MEMORY_RETRIEVAL,
            lambda m: setattr(m.neighbors[1], 'behavior_parameters_json', '{"min_gap"'),
            r'MemoryRetrieval neighbour 1 .* parameters_json is not JSON',
        ),
        (
            codecs.MEMORY_RETRIEVAL,
            lambda m: setattr(m.neighbors[0], 'behavior_parameters_json', '[' * 2000),
            r'MemoryRetrieval neighbour 0 .* parameters_json is nested too deeply',
        ),
        (
            codecs.BEHAVIOR_COMMAND,
            lambda m: setattr(m, 'parameters_json', '[' * 2000 + ']' * 2000),
            r"behavior command '.*': parameters_json is nested too deeply",
        ),
        (codecs.MEMORY_RETRIEVAL, lambda m: setattr(m.neighbors[0], 'score', float('inf')), 'finite or NaN'),
        (codecs.MEMORY_RETRIEVAL, lambda m: setattr(m, 'cluster_id', -7), 'cluster_id must be >= -1'),
    ],
)
def test_hand_found_cases_are_data_errors(typename, edit, why):
    msg = sample_messages()[typename]
    edit(msg)
    with pytest.raises(DataError, match=why):
        codecs.DECODERS[typename](msg)


def test_truncated_bytes_are_a_data_error_naming_the_type():
    raw = serialize(sample_messages()[codecs.ROUTE], codecs.ROUTE)
    with pytest.raises(DataError, match=r'malformed lilo_msgs/msg/Route bytes'):
        codecs.decode(raw[:20], codecs.ROUTE)
