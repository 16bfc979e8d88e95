"""The graph's contract in code: every topic and service with its type and QoS.

``docs/interfaces.md`` documents the same list (rates, frames, producers and consumers); a test keeps the
two in step. Nodes take names, types and QoS from here, never from string literals of their own.
"""

from __future__ import annotations

from dataclasses import dataclass

from lilo_common.messages import codecs as c
from lilo_common.runtime.host import CLOCK_QOS, DERIVED, LATCHED, STREAM, QoS


@dataclass(frozen=True)
class Topic:
    name: str
    msgtype: str
    qos: QoS


@dataclass(frozen=True)
class Service:
    name: str
    srvtype: str


CLOCK = Topic('/clock', c.CLOCK, CLOCK_QOS)
EGO_ODOMETRY = Topic('/lilo/ego/odometry', c.ODOMETRY, STREAM)
EGO_STATE = Topic('/lilo/ego/state', c.EGO_STATE, STREAM)
TRACKED_OBJECTS = Topic('/lilo/tracked_objects', c.TRACKED_OBJECTS, STREAM)
TRAFFIC_LIGHTS = Topic('/lilo/traffic_lights', c.TRAFFIC_LIGHTS, STREAM)
ROUTE = Topic('/lilo/route', c.ROUTE, LATCHED)
MAP = Topic('/lilo/map', c.MAP_REFERENCE, LATCHED)
SCENARIO_RESULT = Topic('/lilo/scenario_result', c.SCENARIO_RESULT, QoS(depth=100, transient_local=True))
SCENE_TENSORS = Topic('/lilo/perception/scene_tensors', c.SCENE_TENSORS, DERIVED)
MOTION_DESCRIPTION = Topic('/lilo/perception/motion_description', c.MOTION_DESCRIPTION, DERIVED)
SCENE_EMBEDDING = Topic('/lilo/encoder/embedding', c.SCENE_EMBEDDING, DERIVED)
BEHAVIOR_COMMAND = Topic('/lilo/behavior_command', c.BEHAVIOR_COMMAND, LATCHED)
ACTIVE_BEHAVIOR = Topic('/lilo/planner/active_behavior', c.BEHAVIOR_COMMAND, LATCHED)
TRAJECTORY = Topic('/lilo/planner/trajectory', c.TRAJECTORY, DERIVED)
PROPOSALS = Topic('/lilo/planner/proposals', c.MARKER_ARRAY, QoS(depth=1))
#: Each node's readiness (latched per publisher, as DDS keeps transient-local samples per writer).
READY = Topic('/lilo/graph/ready', 'lilo_msgs/msg/NodeReady', LATCHED)
#: How sim_bridge reads it: a keyless topic's reader history is shared by all its writers, so a depth-1 reader
#: that joins late gets one node's sample; room for every node's (tf2_ros reads /tf_static the same way).
READY_READER_QOS = QoS(depth=100, transient_local=True)
#: What Foxglove / RViz draw: map -> base_link, and the scene as markers (viz node).
TF = Topic('/tf', 'tf2_msgs/msg/TFMessage', QoS(depth=100))
SCENE_MARKERS = Topic('/lilo/viz/scene', c.MARKER_ARRAY, QoS(depth=1))
MAP_MARKERS = Topic('/lilo/viz/map', c.MARKER_ARRAY, LATCHED)
# Slots for the memory and reasoner nodes (not produced by the current graph).
MEMORY_RETRIEVAL = Topic('/lilo/memory/retrieval', c.MEMORY_RETRIEVAL, DERIVED)
REASONER_DECISION = Topic('/lilo/reasoner/decision', c.REASONER_DECISION, LATCHED)

NEXT_SCENARIO = Service('/lilo/sim_bridge/next_scenario', c.TRIGGER)
ADD_EXPERIENCE = Service('/lilo/memory/add_experience', c.ADD_EXPERIENCE)
EVOLVE_MEMORY = Service('/lilo/memory/evolve', c.TRIGGER)

TOPICS = (
    CLOCK,
    EGO_ODOMETRY,
    EGO_STATE,
    TRACKED_OBJECTS,
    TRAFFIC_LIGHTS,
    ROUTE,
    MAP,
    SCENARIO_RESULT,
    SCENE_TENSORS,
    MOTION_DESCRIPTION,
    SCENE_EMBEDDING,
    BEHAVIOR_COMMAND,
    ACTIVE_BEHAVIOR,
    TRAJECTORY,
    PROPOSALS,
    READY,
    TF,
    SCENE_MARKERS,
    MAP_MARKERS,
    MEMORY_RETRIEVAL,
    REASONER_DECISION,
)
SERVICES = (NEXT_SCENARIO, ADD_EXPERIENCE, EVOLVE_MEMORY)
#: What sim_bridge publishes for a tick and a scenario: the inputs a replayed bag feeds to the planner.
SIM_FRAME_TOPICS = (CLOCK.name, ROUTE.name, MAP.name, EGO_STATE.name, TRACKED_OBJECTS.name, TRAFFIC_LIGHTS.name)
#: Produced once memory and reasoner nodes exist; everything else is live in today's graph.
SLOT_TOPICS = (MEMORY_RETRIEVAL.name, BEHAVIOR_COMMAND.name, REASONER_DECISION.name)
SLOT_SERVICES = (ADD_EXPERIENCE.name, EVOLVE_MEMORY.name)
