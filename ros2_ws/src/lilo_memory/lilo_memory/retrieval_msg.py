"""A :class:`~lilo_memory.retrieval.Retrieval` to and from its MemoryRetrieval message, whole.

The memory node publishes with :func:`retrieval_to_msg`; the reasoner node and the graph's decision tap read
with :func:`msg_to_retrieval`. Each neighbour travels with its best behavior's parameters (hash-checked on the
way back), its score and the default's, and its stored description, so the graph's reasoner builds the same
candidates, few-shot examples and memory vote as the direct run (``lilo eval --planner lilodriver``) from
the same memory, grid-made winners and gains included.

lilo_common's codec carries behaviors generically (name, hash, a dict); here they become validated
:class:`BehaviorParameters`. :func:`msg_to_retrieval` raises only :class:`DataError`, naming the message
and the neighbour, so the reasoner's error policy refuses one bad retrieval and keeps running.
"""

from __future__ import annotations

from lilo_common.errors import ConfigError, DataError
from lilo_common.messages import codecs
from lilo_memory.retrieval import Estimate, Neighbour, Retrieval
from lilo_planner.behavior import BehaviorParameters
from lilo_planner.behavior_command import behavior_to_command, command_to_behavior

SOURCE = 'memory'


def retrieval_to_msg(r: Retrieval, scenario_token: str, time_us: int):
    neighbours = tuple(
        codecs.NeighbourData(
            n.experience_id,
            n.scenario_token,
            n.scenario_type,
            n.distance,
            n.cluster_id,
            behavior_to_command(n.best_behavior, SOURCE),
            n.best_score,
            n.default_score,
            n.description,
        )
        for n in r.neighbours
    )
    proven = None if r.proven_behavior is None else behavior_to_command(r.proven_behavior, SOURCE, time_us=time_us)
    evidence = tuple(
        codecs.EvidenceData(behavior_to_command(e.behavior, SOURCE), e.gain, e.observed, e.support) for e in r.evidence
    )
    return codecs.retrieval_data_to_msg(
        codecs.RetrievalData(
            scenario_token, time_us, neighbours, r.cluster_id, proven, r.proven_gain, r.margin, evidence
        )
    )


def _behavior(data: codecs.BehaviorCommandData, what: str) -> BehaviorParameters:
    try:
        return command_to_behavior(data)
    except ConfigError as err:
        raise DataError(f'{codecs.MEMORY_RETRIEVAL} {what}: {err}') from None


def msg_to_retrieval(msg) -> Retrieval:
    """The retrieval the memory node published; DataError if the message is malformed or a behavior in it is
    invalid or disagrees with its hash."""
    data = codecs.msg_to_retrieval_data(msg)
    neighbours = tuple(
        Neighbour(
            n.experience_id,
            n.scenario_token,
            n.scenario_type,
            n.distance,
            n.cluster_id,
            _behavior(n.behavior, f'neighbour {i} ({n.scenario_token!r})'),
            n.score,
            n.default_score,
            n.description,
        )
        for i, n in enumerate(data.neighbours)
    )
    proven = None if data.proven is None else _behavior(data.proven, 'proven_behavior')
    evidence = tuple(
        Estimate(_behavior(e.behavior, f'evidence {i}'), e.gain, e.observed, e.support)
        for i, e in enumerate(data.evidence)
    )
    return Retrieval(neighbours, data.cluster_id, proven, data.proven_gain, data.margin, evidence)
