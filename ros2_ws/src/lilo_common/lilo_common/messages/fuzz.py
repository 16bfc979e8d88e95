"""Seeded mutation of the graph's messages: what the decoder fuzz test and ``lilo bench fuzz`` run.

For every message type in :data:`codecs.DECODERS`, a valid sample is serialized to CDR and mutated —
random bytes overwritten, a 4-byte word (often a sequence length) set to an extreme, the buffer cut short
or extended, an 8-byte float slot set to NaN or infinity — then decoded with :func:`codecs.decode`. The
outcome of each input is counted as ``ok``, ``DataError`` or the class name of anything else escaping the
decoder (a bug: only ``ok`` and ``DataError`` may be non-zero).
"""

from __future__ import annotations

import struct
from collections import Counter

import numpy as np

from lilo_common.errors import DataError
from lilo_common.messages import codecs
from lilo_common.messages.typestore import serialize
from lilo_common.planning import Trajectory
from lilo_common.state import EgoState, TrackedObjects, TrafficLightStatus

_EXTREME_WORDS = (0xFFFFFFFF, 0x7FFFFFFF, 0x80000000, 0x00010000, 0, 1, 255, 200, 3, 0xFFFFFF80)
_FLOAT_SLOTS = (float('nan'), float('inf'), float('-inf'), 1e308, -0.0)


def sample_messages() -> dict[str, object]:
    """One valid, non-trivial message of each decoded type."""
    t = 1_622_548_800_000_000
    ego = EgoState(t, 10.0, -2.0, 0.3, vx=5.0, ax=0.5, steering_angle=0.05)
    objects = TrackedObjects(
        tokens=['b1', 'b2'],
        track_tokens=['t1', 't2'],
        types=np.array([0, 1], dtype=np.int8),
        pose=np.array([[1.0, 2.0, 0.1], [5.0, -1.0, 3.0]]),
        size=np.array([[4.6, 2.0, 1.6], [0.8, 0.8, 1.8]]),
        velocity=np.array([[3.0, 0.0], [0.0, 1.0]]),
    )
    steps = np.arange(6, dtype=np.int64)
    states = np.zeros((6, 11))
    states[:, 0] = steps * 0.5
    trajectory = Trajectory(t + steps * 100_000, states)
    tensors = codecs.SceneTensorsData(
        'a1',
        t,
        {'ego': np.arange(6, dtype=np.float32).reshape(2, 3), 'lanes': np.ones((2, 2, 2), dtype=np.float32)},
        {'lanes': np.array([[1, 0], [1, 1]], dtype=bool)},
    )
    embedding = codecs.EmbeddingData('a1', t, np.ones(8, dtype=np.float32) / 8**0.5, ['x', 'y'], np.array([0.3, 0.7]))
    command = codecs.BehaviorCommandData('cautious', 'abc123', {'min_gap': 2.0, 'lateral_offsets': [0.0, 1.0]})
    result = codecs.ScenarioResultData('a1', 'changing_lane', 'log', 'pdm_closed', 87.5, {'m': 1.0}, 150, 2)
    route = codecs.RouteInfo('a1', 'changing_lane', 'log', ['100', '20'], (1.0, 2.0, 0.5), 150, t)
    neighbours = (
        codecs.NeighbourData('e1', 'b1', 'changing_lane', 0.05, 2, command, 91.0, 84.5, 'ego at 8.0 m/s'),
        codecs.NeighbourData('e2', 'b2', 'changing_lane', 0.25, -1, command, float('nan'), float('nan'), ''),
    )
    evidence = (codecs.EvidenceData(command, 4.5, 6.0, 7), codecs.EvidenceData(command, 0.0, float('nan'), 0))
    retrieval = codecs.RetrievalData('a1', t, neighbours, 2, command, 6.5, 1.0, evidence)
    return {
        codecs.EGO_STATE: codecs.ego_state_to_msg(ego),
        codecs.TRACKED_OBJECTS: codecs.tracked_objects_to_msg(objects, t),
        codecs.TRAFFIC_LIGHTS: codecs.traffic_lights_to_msg({'10': TrafficLightStatus.RED, '11': 0}, t),
        codecs.ROUTE: codecs.route_to_msg(route),
        codecs.TRAJECTORY: codecs.trajectory_to_msg(trajectory, t, 'pdm_closed', 'cautious', 'abc123'),
        codecs.SCENE_TENSORS: codecs.scene_tensors_to_msg(tensors),
        codecs.SCENE_EMBEDDING: codecs.embedding_to_msg(embedding),
        codecs.BEHAVIOR_COMMAND: codecs.behavior_command_to_msg(command),
        codecs.SCENARIO_RESULT: codecs.scenario_result_to_msg(result),
        codecs.MEMORY_RETRIEVAL: codecs.retrieval_data_to_msg(retrieval),
    }


def mutate(raw: bytes, rng: np.random.Generator) -> bytes:
    """One seeded mutation of a CDR buffer (the 4-byte encapsulation header is kept most of the time)."""
    data = bytearray(raw)
    kind = int(rng.integers(6))
    start = 4 if rng.random() < 0.9 else 0
    if kind == 0:  # a few random bytes
        for _ in range(int(rng.integers(1, 5))):
            data[int(rng.integers(start, len(data)))] = int(rng.integers(256))
    elif kind == 1:  # an aligned word (a length, an enum, a count) set to an extreme
        pos = start + 4 * int(rng.integers(max(1, (len(data) - start) // 4)))
        data[pos : pos + 4] = struct.pack('<I', _EXTREME_WORDS[int(rng.integers(len(_EXTREME_WORDS)))])
    elif kind == 2:  # an aligned float64 slot set to NaN / infinity / huge
        pos = start + 8 * int(rng.integers(max(1, (len(data) - start) // 8)))
        data[pos : pos + 8] = struct.pack('<d', _FLOAT_SLOTS[int(rng.integers(len(_FLOAT_SLOTS)))])
    elif kind == 3:  # cut short
        del data[int(rng.integers(0, len(data))) :]
    elif kind == 4:  # trailing garbage
        data += bytes(rng.integers(0, 256, int(rng.integers(1, 32)), dtype=np.uint8))
    else:  # one byte set to an out-of-range enum / int8 value
        data[int(rng.integers(start, len(data)))] = int(rng.choice([3, 4, 127, 128, 200, 255]))
    return bytes(data[: len(data)])


def fuzz(per_type: int, seed: int = 0) -> dict[str, dict[str, int]]:
    """{message type: {'ok': n, 'DataError': n, <other exception class>: n}} over ``per_type`` inputs each."""
    out = {}
    for i, (typename, msg) in enumerate(sorted(sample_messages().items())):
        raw = serialize(msg, typename)
        rng = np.random.default_rng([seed, i])
        counts: Counter = Counter(ok=0, DataError=0)
        for _ in range(per_type):
            try:
                codecs.decode(mutate(raw, rng), typename)
                counts['ok'] += 1
            except DataError:
                counts['DataError'] += 1
            except Exception as err:  # counted: this is the bug the fuzz run exists to find
                counts[type(err).__name__] += 1
        out[typename] = dict(counts)
    return out
