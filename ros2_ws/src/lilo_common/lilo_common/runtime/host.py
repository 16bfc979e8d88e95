"""The small host interface every LiloDriver node is written against, and the node base class.

A node never touches rclpy: it asks its host for publishers, subscriptions, services and timers, reads
its typed parameters and clock from it, and logs through it. Messages are always the rosbags typestore
classes of :mod:`lilo_common.messages.typestore`; the rclpy host converts them to and from rclpy's classes
through CDR, which both sides generate from the same ``.msg`` files.

Two hosts implement it: :mod:`lilo_common.runtime.lockstep` (all nodes in one deterministic process) and
:mod:`lilo_common.runtime.rclpy_host` (one real ``rclpy.node.Node`` per process).
"""

from __future__ import annotations

import logging
from abc import ABC, abstractmethod
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from lilo_common.errors import LiloError
from lilo_common.messages.typestore import deserialize
from lilo_common.runtime.parameters import Parameters, ParamSpec


class NodeFault(LiloError):
    """A fault the node cannot recover from (its model, map or store is gone): the host stops the node and
    names it. Anything else a callback raises is one refused message (see :class:`LiloNode`)."""


@dataclass(frozen=True)
class QoS:
    """The QoS policies the graph uses (a subset of rclpy's QoSProfile, with its names)."""

    depth: int = 10
    reliable: bool = True
    transient_local: bool = False

    def describe(self) -> str:
        return (
            f'{"reliable" if self.reliable else "best_effort"}, '
            f'{"transient_local" if self.transient_local else "volatile"}, keep_last({self.depth})'
        )


#: Per-tick data: every frame matters, so reliable with room for a burst (the history frames at start).
STREAM = QoS(depth=50)
#: Per-tick data one graph node derives for another (scene tensors, motion descriptions, embeddings, retrievals,
#: trajectories): a stream whose writer also hands its recent samples to a reader it matches late. Why: DDS
#: matches each new reader with each writer on its own time, after both nodes are up, and a volatile writer
#: drops what it wrote before the match (sim_bridge checks its own writers' matches; these links have no such
#: check). Frame 0's scene tensors lost that way left a lockstep run waiting for frame 0's decision for good.
DERIVED = QoS(depth=STREAM.depth, transient_local=True)
#: Scenario-level data (route, map, behavior command): the last value, delivered to late joiners.
LATCHED = QoS(depth=1, transient_local=True)
#: /clock as rclpy's TimeSource subscribes to it.
CLOCK_QOS = QoS(depth=1, reliable=False)


class Publisher(ABC):
    @abstractmethod
    def publish(self, msg) -> None: ...

    @abstractmethod
    def subscription_count(self) -> int:
        """Subscriptions matched with this publisher now (rclpy: ``get_subscription_count``)."""

    @abstractmethod
    def wait_for_all_acked(self, timeout_s: float) -> bool:
        """True once every reliable subscriber has received what was published (rclpy's
        ``wait_for_all_acked``); False if that did not happen within ``timeout_s`` (0: just ask)."""


class NodeHost(ABC):
    """What a node may use. ``params`` holds the node's validated parameters."""

    name: str
    params: Parameters
    logger: logging.Logger

    @abstractmethod
    def create_publisher(self, topic: str, msgtype: str, qos: QoS) -> Publisher: ...

    @abstractmethod
    def create_subscription(self, topic: str, msgtype: str, callback: Callable[[Any], None], qos: QoS) -> None: ...

    @abstractmethod
    def create_service(self, name: str, srvtype: str, callback: Callable[[Any], Any]) -> None:
        """``callback(request) -> response`` with ``<srvtype>_Request``/``_Response`` typestore messages."""

    @abstractmethod
    def create_timer(self, period_s: float, callback: Callable[[], None], *, steady: bool = False) -> None:
        """A periodic timer on the node's clock (sim time when use_sim_time), or on steady time."""

    @abstractmethod
    def now_us(self) -> int:
        """The node's ROS clock in microseconds (the /clock time when use_sim_time)."""

    @abstractmethod
    def steady_s(self) -> float:
        """Monotonic seconds (timeouts)."""

    @abstractmethod
    def wall_us(self) -> int:
        """The system clock in microseconds (what a node without sim time reads as ROS time): the stamp of an
        event before sim time exists, such as a node coming up before the first /clock."""

    @abstractmethod
    def request_shutdown(self, reason: str, *, failed: bool = False) -> None:
        """Ask the host to stop the graph: the last scenario is done, or (``failed``) the run could not do its
        job — the graph never became ready, a result was never acknowledged —, and the process exits non-zero."""


def _stamp(msg) -> str:
    try:
        stamp = msg.header.stamp
        return f'{int(stamp.sec) * 1_000_000 + int(stamp.nanosec) // 1000} us'
    except Exception:  # a message without a header, or a garbled one
        return 'no stamp'


class LiloNode:
    """Base of the graph's nodes: its ROS name and package, its parameter schema, the host it runs on, and
    THE per-callback error policy.

    Subclasses set ``NAME``, ``PACKAGE`` and ``PARAMETERS`` and create their endpoints in ``__init__``, with
    :meth:`subscribe` and :meth:`timer`. Both run the callback under the policy: when it raises, the node
    logs the error with the topic and the message's stamp, counts it in ``refused[topic]``, refuses that one
    message (or tick) and keeps running. What a refused input leaves undone is the safe outcome: a planner
    tick that raises publishes no trajectory, and the simulator brakes. Only a :class:`NodeFault` (or a
    ``MemoryError``) passes through, and the host stops the node naming it (the lockstep graph as
    ``NodeDied``; under rclpy the process exits with status 2 and the message).
    """

    NAME: str = ''
    PACKAGE: str = ''
    PARAMETERS: tuple[ParamSpec, ...] = ()

    def __init__(self, host: NodeHost):
        self.host = host
        self.params = host.params
        self.log = host.logger
        self.refused: Counter[str] = Counter()

    def subscribe(self, topic, callback: Callable[[Any], None]) -> None:
        """Subscribe to ``topic`` (a :class:`lilo_common.runtime.topics.Topic`) under the error policy."""
        name, msgtype = topic.name, topic.msgtype

        def on_message(msg) -> None:
            try:
                if isinstance(msg, (bytes, bytearray, memoryview)):  # the rclpy host hands over raw CDR
                    msg = deserialize(bytes(msg), msgtype)
                callback(msg)
            except (NodeFault, MemoryError):
                raise
            except Exception as err:
                self._refuse(name, _stamp(msg), err)

        on_message.takes_raw = True
        self.host.create_subscription(name, msgtype, on_message, topic.qos)

    def timer(self, period_s: float, callback: Callable[[], None], *, steady: bool = False) -> None:
        """A host timer under the error policy (a tick that raises is skipped, the next one runs)."""
        label = f'timer {period_s:g} s'

        def on_tick() -> None:
            try:
                callback()
            except (NodeFault, MemoryError):
                raise
            except Exception as err:
                self._refuse(label, f'at {self.host.now_us()} us', err)

        self.host.create_timer(period_s, on_tick, steady=steady)

    def _refuse(self, source: str, stamp: str, err: Exception) -> None:
        self.refused[source] += 1
        detail = str(err) if isinstance(err, LiloError) else f'{type(err).__name__}: {err}'
        self.log.error(
            '%s: refused %s (%s; %d refused so far): %s', self.NAME, source, stamp, self.refused[source], detail
        )

    @classmethod
    def param_file_name(cls) -> str:
        return f'{cls.NAME}.param.yaml'

    def close(self) -> None:
        """Release what the node holds (files, models); called once when the host stops."""
