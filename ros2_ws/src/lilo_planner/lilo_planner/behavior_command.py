"""Behavior parameters to and from the behavior-command message content, with the hash check.

The planner node, the reasoner and the tests build and check commands here, so the rule (a command whose
parameters do not hash to its ``hash`` is refused) has one implementation outside any node.
"""

from __future__ import annotations

from lilo_common.errors import ConfigError
from lilo_common.messages import codecs
from lilo_planner.behavior import BehaviorParameters


def behavior_to_command(
    behavior: BehaviorParameters, source: str, rationale: str = '', time_us: int = 0
) -> codecs.BehaviorCommandData:
    return codecs.BehaviorCommandData(
        behavior.name, behavior.value_hash, behavior.to_dict(), source, rationale, time_us
    )


def command_to_behavior(data: codecs.BehaviorCommandData) -> BehaviorParameters:
    """The command's parameters, checked against its hash (ConfigError naming both when they differ)."""
    behavior = BehaviorParameters.from_dict(
        {**data.parameters, 'name': data.name}, source=f'behavior command {data.name!r}'
    )
    if data.hash and behavior.value_hash != data.hash:
        raise ConfigError(
            f'behavior command {data.name!r}: parameters hash to {behavior.value_hash}, the command says {data.hash}'
        )
    return behavior
