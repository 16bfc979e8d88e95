"""Codecs between LiloDriver's core types and the graph's messages (rosbags typestore classes).

Every pair round-trips exactly: times are integer microseconds carried as (sec, nanosec), headings travel
as plain floats (lilo_msgs/PlanarPose, lilo_msgs/EgoState) rather than quaternions, so a node that decodes
what another encoded sees bit-identical values and the graph gives the same closed-loop scores as a direct
call. nav_msgs/Odometry and the MarkerArray are encoded for ROS tools only and never decoded by a node.

lilo_common sits below the planner and perception packages, so behavior parameters and scene tensors are
carried generically (a dict and named arrays); the owning package builds its own type from them.

Every decoder (``msg_to_*``, registered in :data:`DECODERS`) raises only :class:`DataError` on a malformed
message — a value out of its type's range, an unknown enum, a length that does not match, a NaN or infinity
in a pose — and :func:`decode` does the same for raw CDR bytes. So a node's error policy refuses one bad
message and keeps running (a seeded fuzz test and ``lilo bench fuzz`` hold every decoder to it).
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from lilo_common.errors import DataError
from lilo_common.messages.typestore import deserialize, make
from lilo_common.planning import Trajectory
from lilo_common.state import EgoState, StateIndex, TrackedObjects, TrafficLights, TrafficLightStatus

MAP_FRAME = 'map'
EGO_FRAME = 'ego'
BASE_LINK = 'base_link'

EGO_STATE = 'lilo_msgs/msg/EgoState'
ODOMETRY = 'nav_msgs/msg/Odometry'
TRACKED_OBJECTS = 'lilo_msgs/msg/TrackedObjectArray'
TRAFFIC_LIGHTS = 'lilo_msgs/msg/TrafficLightStateArray'
ROUTE = 'lilo_msgs/msg/Route'
MAP_REFERENCE = 'lilo_msgs/msg/MapReference'
TRAJECTORY = 'lilo_msgs/msg/Trajectory'
SCENE_TENSORS = 'lilo_msgs/msg/SceneTensors'
MOTION_DESCRIPTION = 'lilo_msgs/msg/MotionDescription'
SCENE_EMBEDDING = 'lilo_msgs/msg/SceneEmbedding'
BEHAVIOR_COMMAND = 'lilo_msgs/msg/BehaviorCommand'
SCENARIO_RESULT = 'lilo_msgs/msg/ScenarioResult'
MEMORY_RETRIEVAL = 'lilo_msgs/msg/MemoryRetrieval'
MEMORY_NEIGHBOR = 'lilo_msgs/msg/MemoryNeighbor'
REASONER_DECISION = 'lilo_msgs/msg/ReasonerDecision'
CLOCK = 'rosgraph_msgs/msg/Clock'
MARKER_ARRAY = 'visualization_msgs/msg/MarkerArray'
TRIGGER = 'std_srvs/srv/Trigger'
ADD_EXPERIENCE = 'lilo_msgs/srv/AddExperience'

_STATE_FIELDS = (
    'x',
    'y',
    'heading',
    'velocity_x',
    'velocity_y',
    'acceleration_x',
    'acceleration_y',
    'steering_angle',
    'steering_rate',
    'angular_velocity',
    'angular_acceleration',
)
assert len(_STATE_FIELDS) == StateIndex.size()

#: Decoder of each message type a node decodes: ``DECODERS[typename](msg)``.
DECODERS: dict[str, Callable] = {}
#: What a malformed message can raise inside a decoder besides DataError (numpy casts, enums, reshapes).
_MALFORMED = (ValueError, TypeError, OverflowError, KeyError, IndexError, AttributeError, UnicodeError)


def _decoder(typename: str):
    """Register a decoder and turn whatever a malformed message makes it raise into DataError."""

    def wrap(fn):
        @functools.wraps(fn)
        def decoder(msg):
            try:
                return fn(msg)
            except DataError:
                raise
            except _MALFORMED as err:
                raise DataError(f'malformed {typename} message: {type(err).__name__}: {err}') from None

        DECODERS[typename] = decoder
        return decoder

    return wrap


def decode(raw: bytes, typename: str):
    """Raw CDR bytes of ``typename`` to the core type its decoder gives; DataError if malformed."""
    if typename not in DECODERS:
        raise DataError(f'no decoder for message type {typename!r}')
    return DECODERS[typename](deserialize(raw, typename))


def _finite(array: np.ndarray, what: str) -> np.ndarray:
    if not np.all(np.isfinite(array)):
        raise DataError(f'{what} holds NaN or infinity')
    return array


def _int8(values: list[int], what: str) -> np.ndarray:
    if any(not -128 <= v <= 127 for v in values):
        raise DataError(f'{what} out of range: {[v for v in values if not -128 <= v <= 127][:3]}')
    return np.array(values, dtype=np.int8)


# --- time ---------------------------------------------------------------------------------------------


def time_msg(time_us: int):
    sec, usec = divmod(int(time_us), 1_000_000)
    return make('builtin_interfaces/msg/Time', sec=sec, nanosec=usec * 1000)


def time_us_of(stamp) -> int:
    return int(stamp.sec) * 1_000_000 + int(stamp.nanosec) // 1000


def header(time_us: int, frame_id: str = MAP_FRAME):
    return make('std_msgs/msg/Header', stamp=time_msg(time_us), frame_id=frame_id)


def stamp_us(msg) -> int:
    """The header stamp of any stamped message, in microseconds."""
    return time_us_of(msg.header.stamp)


def clock_msg(time_us: int):
    return make(CLOCK, clock=time_msg(time_us))


# --- ego ----------------------------------------------------------------------------------------------


def ego_state_to_msg(state: EgoState):
    return make(EGO_STATE, header=header(state.time_us), **dict(zip(_STATE_FIELDS, map(float, state.to_array()))))


@_decoder(EGO_STATE)
def msg_to_ego_state(msg) -> EgoState:
    values = _finite(np.array([getattr(msg, name) for name in _STATE_FIELDS], dtype=float), 'ego state')
    return EgoState.from_array(stamp_us(msg), values)


def ego_state_to_odometry(state: EgoState):
    """nav_msgs/Odometry of the rear axle: pose in ``map``, twist in ``base_link`` (ROS convention)."""
    half = 0.5 * state.heading
    pose = make(
        'geometry_msgs/msg/Pose',
        position=make('geometry_msgs/msg/Point', x=state.x, y=state.y, z=0.0),
        orientation=make('geometry_msgs/msg/Quaternion', x=0.0, y=0.0, z=float(np.sin(half)), w=float(np.cos(half))),
    )
    twist = make(
        'geometry_msgs/msg/Twist',
        linear=make('geometry_msgs/msg/Vector3', x=state.vx, y=state.vy, z=0.0),
        angular=make('geometry_msgs/msg/Vector3', x=0.0, y=0.0, z=state.yaw_rate),
    )
    return make(
        ODOMETRY,
        header=header(state.time_us),
        child_frame_id=BASE_LINK,
        pose=make('geometry_msgs/msg/PoseWithCovariance', pose=pose),
        twist=make('geometry_msgs/msg/TwistWithCovariance', twist=twist),
    )


# --- tracked objects and traffic lights ---------------------------------------------------------------


def tracked_objects_to_msg(objects: TrackedObjects, time_us: int):
    items = [
        make(
            'lilo_msgs/msg/TrackedObject',
            track_id=objects.track_tokens[i],
            token=objects.tokens[i],
            type=int(objects.types[i]),
            pose=make(
                'lilo_msgs/msg/PlanarPose',
                x=float(objects.pose[i, 0]),
                y=float(objects.pose[i, 1]),
                heading=float(objects.pose[i, 2]),
            ),
            size=make(
                'geometry_msgs/msg/Vector3',
                x=float(objects.size[i, 0]),
                y=float(objects.size[i, 1]),
                z=float(objects.size[i, 2]),
            ),
            velocity=make(
                'geometry_msgs/msg/Vector3', x=float(objects.velocity[i, 0]), y=float(objects.velocity[i, 1]), z=0.0
            ),
        )
        for i in range(len(objects))
    ]
    return make(TRACKED_OBJECTS, header=header(time_us), objects=items)


@_decoder(TRACKED_OBJECTS)
def msg_to_tracked_objects(msg) -> TrackedObjects:
    objs = msg.objects
    return TrackedObjects(
        tokens=[o.token for o in objs],
        track_tokens=[o.track_id for o in objs],
        types=_int8([int(o.type) for o in objs], 'tracked object type'),
        pose=_finite(
            np.array([(o.pose.x, o.pose.y, o.pose.heading) for o in objs], dtype=float).reshape(-1, 3),
            'tracked object pose',
        ),
        size=_finite(
            np.array([(o.size.x, o.size.y, o.size.z) for o in objs], dtype=float).reshape(-1, 3),
            'tracked object size',
        ),
        velocity=_finite(
            np.array([(o.velocity.x, o.velocity.y) for o in objs], dtype=float).reshape(-1, 2),
            'tracked object velocity',
        ),
    )


def traffic_lights_to_msg(lights: TrafficLights, time_us: int):
    states = [
        make('lilo_msgs/msg/TrafficLightState', lane_connector_id=str(cid), status=int(status))
        for cid, status in lights.items()
    ]
    return make(TRAFFIC_LIGHTS, header=header(time_us), states=states)


@_decoder(TRAFFIC_LIGHTS)
def msg_to_traffic_lights(msg) -> TrafficLights:
    known = {int(v) for v in TrafficLightStatus}
    bad = [int(s.status) for s in msg.states if int(s.status) not in known]
    if bad:
        raise DataError(f'traffic light status {bad[0]} is not one of {sorted(known)}')
    return {s.lane_connector_id: TrafficLightStatus(s.status) for s in msg.states}


# --- scenario-level (latched) -------------------------------------------------------------------------


@dataclass(frozen=True)
class RouteInfo:
    """What a Route message carries (the planner's initialization, minus the map)."""

    scenario_token: str
    scenario_type: str
    log_name: str
    roadblock_ids: list[str]
    mission_goal: tuple[float, float, float] | None
    num_iterations: int
    time_us: int


def route_to_msg(info: RouteInfo):
    goal = info.mission_goal or (0.0, 0.0, 0.0)
    return make(
        ROUTE,
        header=header(info.time_us),
        scenario_token=info.scenario_token,
        scenario_type=info.scenario_type,
        log_name=info.log_name,
        roadblock_ids=list(info.roadblock_ids),
        has_mission_goal=info.mission_goal is not None,
        mission_goal=make('lilo_msgs/msg/PlanarPose', x=float(goal[0]), y=float(goal[1]), heading=float(goal[2])),
        num_iterations=int(info.num_iterations),
    )


@_decoder(ROUTE)
def msg_to_route(msg) -> RouteInfo:
    goal = (msg.mission_goal.x, msg.mission_goal.y, msg.mission_goal.heading) if msg.has_mission_goal else None
    if goal is not None:
        _finite(np.array(goal, dtype=float), 'route mission goal')
    if int(msg.num_iterations) < 0:
        raise DataError(f'route num_iterations must be >= 0, got {msg.num_iterations}')
    return RouteInfo(
        msg.scenario_token,
        msg.scenario_type,
        msg.log_name,
        list(msg.roadblock_ids),
        goal,
        int(msg.num_iterations),
        stamp_us(msg),
    )


def map_reference_to_msg(scenario_token: str, map_root: str, map_name: str, time_us: int):
    return make(
        MAP_REFERENCE, header=header(time_us), scenario_token=scenario_token, map_root=str(map_root), map_name=map_name
    )


# --- trajectory ---------------------------------------------------------------------------------------


def trajectory_to_msg(
    trajectory: Trajectory,
    planned_from_us: int,
    planner_name: str = '',
    behavior_name: str = '',
    behavior_hash: str = '',
):
    states = np.asarray(trajectory.states, dtype=float)
    points = [
        make('lilo_msgs/msg/TrajectoryPoint', stamp=time_msg(t), **dict(zip(_STATE_FIELDS, map(float, row))))
        for t, row in zip(np.asarray(trajectory.time_us).tolist(), states)
    ]
    return make(
        TRAJECTORY,
        header=header(planned_from_us),
        planner_name=planner_name,
        behavior_name=behavior_name,
        behavior_hash=behavior_hash,
        points=points,
    )


@_decoder(TRAJECTORY)
def msg_to_trajectory(msg) -> Trajectory:
    pts = msg.points
    time_us = np.array([time_us_of(p.stamp) for p in pts], dtype=np.int64)
    states = np.array([[getattr(p, name) for name in _STATE_FIELDS] for p in pts], dtype=float)
    return Trajectory(time_us=time_us, states=states.reshape(-1, StateIndex.size()))


# --- scene tensors, description, embedding ------------------------------------------------------------


@dataclass
class SceneTensorsData:
    """Named float arrays of one frame, each with an optional validity mask."""

    scenario_token: str
    time_us: int
    tensors: dict[str, np.ndarray]
    masks: dict[str, np.ndarray] = field(default_factory=dict)


def scene_tensors_to_msg(data: SceneTensorsData):
    unknown = set(data.masks) - set(data.tensors)
    if unknown:
        raise DataError(f'scene tensor masks {sorted(unknown)} have no tensor')
    items = []
    for name, array in data.tensors.items():
        array = np.asarray(array, dtype=np.float32)
        mask = data.masks.get(name)
        mask = np.zeros(0, dtype=np.uint8) if mask is None else np.asarray(mask)
        items.append(
            make(
                'lilo_msgs/msg/Tensor',
                name=name,
                shape=np.array(array.shape, dtype=np.uint32),
                data=np.ascontiguousarray(array).reshape(-1),
                mask_shape=np.array(mask.shape if mask.size else (), dtype=np.uint32),
                mask=mask.astype(np.uint8).reshape(-1),
            )
        )
    return make(
        SCENE_TENSORS, header=header(data.time_us, EGO_FRAME), scenario_token=data.scenario_token, tensors=items
    )


@_decoder(SCENE_TENSORS)
def msg_to_scene_tensors(msg) -> SceneTensorsData:
    tensors, masks = {}, {}
    for t in msg.tensors:
        shape = tuple(int(s) for s in t.shape)
        if int(np.prod(shape)) != len(t.data):
            raise DataError(f'scene tensor {t.name!r} has {len(t.data)} values for shape {shape}')
        tensors[t.name] = np.asarray(t.data, dtype=np.float32).reshape(shape)
        if len(t.mask_shape):
            mask_shape = tuple(int(s) for s in t.mask_shape)
            if int(np.prod(mask_shape)) != len(t.mask):
                raise DataError(f'scene tensor {t.name!r} has {len(t.mask)} mask values for shape {mask_shape}')
            masks[t.name] = np.asarray(t.mask).astype(bool).reshape(mask_shape)
    return SceneTensorsData(msg.scenario_token, stamp_us(msg), tensors, masks)


def motion_description_to_msg(scenario_token: str, time_us: int, text: str):
    return make(MOTION_DESCRIPTION, header=header(time_us, EGO_FRAME), scenario_token=scenario_token, text=text)


@dataclass
class EmbeddingData:
    scenario_token: str
    time_us: int
    embedding: np.ndarray
    class_names: list[str]
    class_probabilities: np.ndarray
    checkpoint_hash: str = ''


def embedding_to_msg(data: EmbeddingData):
    probs = np.asarray(data.class_probabilities, dtype=np.float32).reshape(-1)
    if len(probs) != len(data.class_names):
        raise DataError(f'{len(probs)} class probabilities for {len(data.class_names)} class names')
    return make(
        SCENE_EMBEDDING,
        header=header(data.time_us, EGO_FRAME),
        scenario_token=data.scenario_token,
        embedding=np.asarray(data.embedding, dtype=np.float32).reshape(-1),
        class_names=list(data.class_names),
        class_probabilities=probs,
        checkpoint_hash=data.checkpoint_hash,
    )


@_decoder(SCENE_EMBEDDING)
def msg_to_embedding(msg) -> EmbeddingData:
    probs = _finite(np.asarray(msg.class_probabilities, dtype=np.float32), 'class probabilities')
    if len(probs) != len(msg.class_names):
        raise DataError(f'{len(probs)} class probabilities for {len(msg.class_names)} class names')
    return EmbeddingData(
        msg.scenario_token,
        stamp_us(msg),
        _finite(np.asarray(msg.embedding, dtype=np.float32), 'scene embedding'),
        list(msg.class_names),
        probs,
        msg.checkpoint_hash,
    )


# --- behavior command ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class BehaviorCommandData:
    """A behavior command's content; ``parameters`` is ``BehaviorParameters.to_dict()``."""

    name: str
    hash: str
    parameters: dict
    source: str = 'operator'
    rationale: str = ''
    time_us: int = 0


def behavior_command_to_msg(data: BehaviorCommandData):
    return make(
        BEHAVIOR_COMMAND,
        header=header(data.time_us),
        name=data.name,
        hash=data.hash,
        parameters_json=json.dumps(data.parameters, sort_keys=True),
        source=data.source,
        rationale=data.rationale,
    )


def _parameters(text: str, what: str) -> dict:
    """A behavior's parameters_json as a dict; DataError naming ``what`` when it is not a JSON object."""
    try:
        parameters = json.loads(text)
    except json.JSONDecodeError as err:
        raise DataError(f'{what}: parameters_json is not JSON ({err})') from None
    except RecursionError:  # valid JSON nested past the parser's recursion limit ("[" * 2000)
        raise DataError(f'{what}: parameters_json is nested too deeply') from None
    if not isinstance(parameters, dict):
        raise DataError(f'{what}: parameters_json must be a JSON object')
    return parameters


@_decoder(BEHAVIOR_COMMAND)
def msg_to_behavior_command(msg) -> BehaviorCommandData:
    parameters = _parameters(msg.parameters_json, f'behavior command {msg.name!r}')
    return BehaviorCommandData(msg.name, msg.hash, parameters, msg.source, msg.rationale, stamp_us(msg))


# --- memory retrieval ---------------------------------------------------------------------------------


@dataclass(frozen=True)
class NeighbourData:
    """One MemoryNeighbor's content; ``behavior`` is its best behavior (name, hash, parameters only)."""

    experience_id: str
    scenario_token: str
    scenario_type: str
    distance: float
    cluster_id: int
    behavior: BehaviorCommandData
    score: float  # NaN: no result stored
    default_score: float  # NaN: no result with the default stored
    description: str


@dataclass(frozen=True)
class RetrievalData:
    """A MemoryRetrieval's content; ``proven`` is None when the scene's cluster proved no behavior."""

    scenario_token: str
    time_us: int
    neighbours: tuple[NeighbourData, ...]
    cluster_id: int
    proven: BehaviorCommandData | None
    proven_gain: float
    margin: float  # the memory's improvement margin (CLS-NR points)
    evidence: tuple[EvidenceData, ...] = ()  # best estimate first


@dataclass(frozen=True)
class EvidenceData:
    """One behavior's estimated gain in a MemoryRetrieval (``behavior``: name, hash, parameters only)."""

    behavior: BehaviorCommandData
    gain: float
    observed: float  # NaN: no neighbour measured it
    support: int


def retrieval_data_to_msg(data: RetrievalData):
    neighbours = [
        make(
            MEMORY_NEIGHBOR,
            experience_id=n.experience_id,
            scenario_token=n.scenario_token,
            scenario_type=n.scenario_type,
            distance=float(n.distance),
            cluster_id=int(n.cluster_id),
            behavior_name=n.behavior.name,
            behavior_hash=n.behavior.hash,
            behavior_parameters_json=json.dumps(n.behavior.parameters, sort_keys=True),
            score=float(n.score),
            default_score=float(n.default_score),
            description=n.description,
        )
        for n in data.neighbours
    ]
    proven = make(BEHAVIOR_COMMAND) if data.proven is None else behavior_command_to_msg(data.proven)
    return make(
        MEMORY_RETRIEVAL,
        header=header(data.time_us, EGO_FRAME),
        scenario_token=data.scenario_token,
        neighbors=neighbours,
        cluster_id=int(data.cluster_id),
        proven_behavior=proven,
        proven_gain=float(data.proven_gain),
        improvement_margin=float(data.margin),
        evidence_behaviors=[behavior_command_to_msg(e.behavior) for e in data.evidence],
        evidence_gains=np.array([e.gain for e in data.evidence], dtype=np.float64),
        evidence_observed=np.array([e.observed for e in data.evidence], dtype=np.float64),
        evidence_support=np.array([e.support for e in data.evidence], dtype=np.int32),
    )


def _cluster_id(value: int, what: str) -> int:
    if int(value) < -1:
        raise DataError(f'{what}: cluster_id must be >= -1 (noise), got {value}')
    return int(value)


def _neighbour(n, i: int) -> NeighbourData:
    what = f'{MEMORY_RETRIEVAL} neighbour {i} ({n.scenario_token!r})'
    distance = float(n.distance)
    if not 0.0 <= distance < math.inf:  # NaN fails the test too
        raise DataError(f'{what}: distance must be a finite cosine distance >= 0, got {distance}')
    score, default_score = float(n.score), float(n.default_score)
    if math.isinf(score) or math.isinf(default_score):  # NaN stands for "not simulated"; infinity is garbage
        raise DataError(f'{what}: score and default_score must be finite or NaN, got {score}, {default_score}')
    behavior = BehaviorCommandData(
        n.behavior_name, n.behavior_hash, _parameters(n.behavior_parameters_json, f'{what} behavior')
    )
    return NeighbourData(
        n.experience_id,
        n.scenario_token,
        n.scenario_type,
        distance,
        _cluster_id(n.cluster_id, what),
        behavior,
        score,
        default_score,
        n.description,
    )


@_decoder(MEMORY_RETRIEVAL)
def msg_to_retrieval_data(msg) -> RetrievalData:
    try:
        proven = msg_to_behavior_command(msg.proven_behavior) if msg.proven_behavior.name else None
    except DataError as err:
        raise DataError(f'{MEMORY_RETRIEVAL} proven_behavior: {err}') from None
    gain = float(msg.proven_gain)
    if not math.isfinite(gain):
        raise DataError(f'{MEMORY_RETRIEVAL}: proven_gain must be finite, got {gain}')
    margin = float(msg.improvement_margin)
    if not 0.0 <= margin < math.inf:
        raise DataError(f'{MEMORY_RETRIEVAL}: improvement_margin must be a finite number of points >= 0, got {margin}')
    return RetrievalData(
        msg.scenario_token,
        stamp_us(msg),
        tuple(_neighbour(n, i) for i, n in enumerate(msg.neighbors)),
        _cluster_id(msg.cluster_id, MEMORY_RETRIEVAL),
        proven,
        gain,
        margin,
        _evidence(msg),
    )


def _evidence(msg) -> tuple[EvidenceData, ...]:
    behaviors, gains = list(msg.evidence_behaviors), np.asarray(msg.evidence_gains, dtype=float)
    observed, support = np.asarray(msg.evidence_observed, dtype=float), np.asarray(msg.evidence_support)
    if not len(behaviors) == len(gains) == len(observed) == len(support):
        raise DataError(
            f'{MEMORY_RETRIEVAL}: evidence_behaviors, evidence_gains, evidence_observed and evidence_support '
            f'differ in length ({len(behaviors)}, {len(gains)}, {len(observed)}, {len(support)})'
        )
    if not np.isfinite(gains).all() or np.isinf(observed).any() or (support < 0).any():
        raise DataError(
            f'{MEMORY_RETRIEVAL}: evidence gains must be finite, observed gains finite or NaN, support >= 0'
        )
    out = []
    for i, b in enumerate(behaviors):
        try:
            behavior = msg_to_behavior_command(b)
        except DataError as err:
            raise DataError(f'{MEMORY_RETRIEVAL} evidence {i}: {err}') from None
        out.append(EvidenceData(behavior, float(gains[i]), float(observed[i]), int(support[i])))
    return tuple(out)


# --- scenario result ----------------------------------------------------------------------------------


@dataclass(frozen=True)
class ScenarioResultData:
    scenario_token: str
    scenario_type: str
    log_name: str
    planner_name: str
    score: float
    metrics: dict[str, float]
    iterations: int
    fallback_ticks: int = 0
    behavior_name: str = ''
    behavior_hash: str = ''
    time_us: int = 0


def scenario_result_to_msg(data: ScenarioResultData):
    names = sorted(data.metrics)
    return make(
        SCENARIO_RESULT,
        header=header(data.time_us),
        scenario_token=data.scenario_token,
        scenario_type=data.scenario_type,
        log_name=data.log_name,
        planner_name=data.planner_name,
        behavior_name=data.behavior_name,
        behavior_hash=data.behavior_hash,
        score=float(data.score),
        metric_names=names,
        metric_values=np.array([data.metrics[n] for n in names], dtype=np.float64),
        iterations=int(data.iterations),
        fallback_ticks=int(data.fallback_ticks),
    )


@_decoder(SCENARIO_RESULT)
def msg_to_scenario_result(msg) -> ScenarioResultData:
    return ScenarioResultData(
        msg.scenario_token,
        msg.scenario_type,
        msg.log_name,
        msg.planner_name,
        float(msg.score),
        {n: float(v) for n, v in zip(msg.metric_names, msg.metric_values)},
        int(msg.iterations),
        int(msg.fallback_ticks),
        msg.behavior_name,
        msg.behavior_hash,
        stamp_us(msg),
    )


# --- display ------------------------------------------------------------------------------------------


def proposals_to_markers(
    paths: np.ndarray,
    scores: np.ndarray,
    time_us: int,
    chosen: int | None = None,
    namespace: str = 'pdm_proposals',
    stride: int = 4,
):
    """visualization_msgs/MarkerArray: one LINE_STRIP per proposal (P, T, >=2), coloured by score in [0, 1].

    Every ``stride``-th point is drawn (and the last), which is plenty for display. The first marker is a
    DELETEALL so that RViz drops the previous tick's proposals.
    """
    paths = np.asarray(paths, dtype=float)
    keep = np.unique(np.append(np.arange(0, paths.shape[1], stride), paths.shape[1] - 1))
    paths = paths[:, keep]
    scores = np.clip(np.nan_to_num(np.asarray(scores, dtype=float)), 0.0, 1.0)
    hdr = header(time_us)
    markers = [make('visualization_msgs/msg/Marker', header=hdr, ns=namespace, id=0, action=3)]
    identity = make('geometry_msgs/msg/Quaternion', w=1.0)
    for i, (path, score) in enumerate(zip(paths, scores)):
        is_chosen = chosen is not None and i == chosen
        markers.append(
            make(
                'visualization_msgs/msg/Marker',
                header=hdr,
                ns=namespace,
                id=i + 1,
                type=4,
                action=0,
                pose=make('geometry_msgs/msg/Pose', orientation=identity),
                scale=make('geometry_msgs/msg/Vector3', x=0.4 if is_chosen else 0.15),
                color=make(
                    'std_msgs/msg/ColorRGBA',
                    r=float(1.0 - score),
                    g=float(score),
                    b=1.0 if is_chosen else 0.0,
                    a=1.0 if is_chosen else 0.6,
                ),
                points=[make('geometry_msgs/msg/Point', x=float(p[0]), y=float(p[1]), z=0.0) for p in path],
            )
        )
    return make(MARKER_ARRAY, markers=markers)
