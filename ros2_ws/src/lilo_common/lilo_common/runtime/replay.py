"""Feed a recorded bag back into nodes on the lockstep host (rosbag-replay regression tests).

:func:`read_bag` decodes a rosbag2 with the shared typestore; :func:`replay` publishes the chosen input
topics in their recorded order into a graph holding only the node(s) under test and collects what they
publish on the output topics, for comparison with what the bag recorded on those topics.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import Reader

from lilo_common.errors import DataError
from lilo_common.messages import codecs
from lilo_common.messages.typestore import deserialize
from lilo_common.runtime import topics
from lilo_common.runtime.lockstep import LockstepGraph


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    time_ns: int
    msg: Any


def read_bag(path: str | Path) -> list[BagMessage]:
    """Every message of the bag in recorded order; DataError naming the bag if it is truncated or corrupt."""
    path = Path(path)
    if not (path / 'metadata.yaml').is_file():
        raise DataError(f'{path} is not a rosbag2 folder (no metadata.yaml)')
    try:
        with Reader(path) as reader:
            return [
                BagMessage(conn.topic, conn.msgtype, t, deserialize(raw, conn.msgtype))
                for conn, t, raw in reader.messages()
            ]
    except DataError as err:
        raise DataError(f'{path}: {err}') from None
    except Exception as err:  # rosbags' ReaderError and the MCAP/SQLite errors beneath it
        raise DataError(f'{path}: cannot read the bag (truncated or corrupt): {type(err).__name__}: {err}') from None


def replay(
    graph: LockstepGraph,
    messages: list[BagMessage],
    inputs: set[str],
    outputs: set[str],
    transform: Callable[[BagMessage], Any] | None = None,
) -> dict[str, list]:
    """Publish the ``inputs`` messages (optionally rewritten by ``transform``) and collect ``outputs``.

    The inputs go out in bursts, one per simulator tick (a new burst at each ``/clock``), as sim_bridge
    published them within one callback; a timer the tick's ``/clock`` makes ready fires before the tick's
    frames arrive, as the lockstep host orders any tick (rclpy's executor may). A recorded
    output also ends a burst: the inputs recorded after it (another node's answer within the same tick, such
    as the reasoner's behavior command after the planner's first trajectory) reached the node after it had
    acted on what came before."""
    qos = {t.name: t.qos for t in topics.TOPICS}
    collected: dict[str, list] = {name: [] for name in outputs}
    graph.tap(lambda topic, _type, msg, _t, _q: topic in collected and collected[topic].append(msg))
    burst = []
    for item in messages:
        if item.topic in outputs and burst:
            graph.publish_burst(burst)
            burst = []
        if item.topic not in inputs:
            continue
        if item.topic == topics.CLOCK.name and burst:
            graph.publish_burst(burst)
            burst = []
        burst.append((item.topic, item.msgtype, transform(item) if transform else item.msg, qos[item.topic]))
    if burst:
        graph.publish_burst(burst)
    return collected


#: The topics sim_bridge publishes a scenario on, and behavior commands: what :func:`in_publication_order` orders.
_ORDERED = (*topics.SIM_FRAME_TOPICS, topics.EGO_ODOMETRY.name, topics.BEHAVIOR_COMMAND.name)
#: Before a scenario's first tick: its /clock, then its map and route, then its history frames (sim_bridge's order).
_START_RANK = {topics.CLOCK.name: 0, topics.MAP.name: 1, topics.ROUTE.name: 2}


def in_publication_order(messages: list[BagMessage]) -> list[BagMessage]:
    """A bag recorded over DDS, its sim_bridge inputs and behavior commands in the order they were published.

    A recorder subscribed over the middleware keeps each writer's samples in order, but not the order across
    writers: under load it took a frame's traffic lights after the next tick's /clock, and a scenario's
    history frames before its route. Replayed as recorded, the planner then drops that history (a route
    resets its frames) or misses the frame (stale once the clock moved on). sim_bridge publishes each scenario
    as its /clock, map and route, its history frames up to the first tick, then tick by tick /clock and frame;
    a decision on a tick comes after that tick's frame (the planner waits for it there, in lockstep). Those
    messages are put back in that order (every scenario in recorded order, found by its route: scenarios lie
    days apart in sim time), the others keep their places."""
    starts = [codecs.stamp_us(m.msg) for m in messages if m.topic == topics.ROUTE.name]
    if not starts:
        return list(messages)

    def key(m: BagMessage):
        stamp = codecs.time_us_of(m.msg.clock) if m.topic == topics.CLOCK.name else codecs.stamp_us(m.msg)
        scenario = min(range(len(starts)), key=lambda i: abs(stamp - starts[i]))
        if m.topic in _START_RANK and (m.topic != topics.CLOCK.name or stamp == starts[scenario]):
            return (scenario, 0, _START_RANK[m.topic])
        rank = {topics.CLOCK.name: 0, topics.BEHAVIOR_COMMAND.name: 2}.get(m.topic, 1)
        return (scenario, 1, stamp, rank)

    slots = [i for i, m in enumerate(messages) if m.topic in _ORDERED]
    ordered = sorted((messages[i] for i in slots), key=key)
    out = list(messages)
    for i, m in zip(slots, ordered):
        out[i] = m
    return out
