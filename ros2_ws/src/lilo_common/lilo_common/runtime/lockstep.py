"""The lockstep host: every node of a graph in one process, on simulated clocks, deterministic.

Two virtual clocks, as on a ROS machine with ``use_sim_time``:

- *steady* time, which only the clock source (sim_bridge, ``use_sim_time: false``) uses. The graph jumps
  it straight to the next steady timer, so the simulation runs as fast as the nodes compute;
- *ROS* time, set by each ``/clock`` message as it is delivered; timers of ``use_sim_time`` nodes fire on it.

Delivery and timer rules, as a real rclpy graph can order them (each rule makes a node that assumes a
friendlier order fail here, not only under DDS):

- messages are delivered in publication order (FIFO, subscribers in creation order), and the queue is drained
  completely — including everything the callbacks publish in turn — before the next steady timer fires;
- ROS time changes when a ``/clock`` message is *delivered*: its subscribers get it, and then every sim-time
  timer it made ready fires (in creation order), before any message queued after that ``/clock`` — rclpy's
  executor takes a wait cycle's ready timers before its ready subscriptions, so a node's timer may run
  before the tick's frames arrive (``rclpy/executors.py``, ``_wait_for_ready_callbacks``);
- a timer follows rcl's bookkeeping (``rcl/src/rcl/timer.c``): created at ROS time *now* it is next due at
  *now* + period; a call moves it on by whole periods past the time it ran; a forward ``/clock`` jump makes
  it ready when its due time has passed; a backward jump to before its last call restarts it one period
  after the new time (it does not fire at the jump), and a smaller backward jump leaves it as it was.

Transient-local (latched) publications are kept per publisher (as DDS keeps them per writer: two nodes
latching on one topic each keep their last sample) and handed to later transient-local subscribers, which
keep only the newest ``depth`` of them across all writers (a keyless topic has one instance, whose reader
history holds ``depth`` samples: a depth-1 reader of a topic with several latched writers gets one); a
publisher's subscription count and its acknowledgement state (nothing it published still queued) are what
rclpy's ``get_subscription_count`` and ``wait_for_all_acked`` report. QoS pairs that ROS would not match are
refused, and an exception that leaves a node's callback — a
:class:`~lilo_common.runtime.host.NodeFault`, or any error of a callback registered on the host directly
rather than through the node's error policy (``LiloNode.subscribe``/``timer``) — stops the graph as
:class:`NodeDied` naming the node.
"""

from __future__ import annotations

import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from lilo_common.errors import ConfigError, LiloError
from lilo_common.messages.codecs import time_us_of
from lilo_common.messages.typestore import message_class
from lilo_common.runtime.host import LiloNode, NodeHost, Publisher, QoS
from lilo_common.runtime.parameters import load_param_file, package_config_file, resolve_parameters

CLOCK_TOPIC = '/clock'


class NodeDied(LiloError):
    """A node's callback raised; the graph stops and names the node."""

    def __init__(self, node: str, error: BaseException):
        detail = str(error) if isinstance(error, LiloError) else f'{type(error).__name__}: {error}'
        super().__init__(f'node {node} died: {detail}')
        self.node = node
        self.error = error


@dataclass
class _Subscription:
    node: str
    callback: Callable[[Any], None]
    qos: QoS


@dataclass
class _Topic:
    name: str
    msgtype: str
    subscriptions: list[_Subscription] = field(default_factory=list)
    publisher_qos: list[QoS] = field(default_factory=list)
    publishers: list[str] = field(default_factory=list)  # node names, in creation order
    latched: dict[int, tuple[QoS, deque]] = field(default_factory=dict)  # publisher id -> its last (seq, msg)


@dataclass
class _Timer:
    """rcl's timer state: when it last ran (``last_call_time``) and when it is next due (``next_call_time``)."""

    node: str
    period_ns: int
    callback: Callable[[], None]
    on_sim_time: bool
    last_ns: int
    next_ns: int
    order: int

    def call(self, now_ns: int) -> None:
        """``rcl_timer_call``: the next due time moves on by whole periods until it is past ``now_ns``."""
        self.last_ns = now_ns
        self.next_ns += self.period_ns
        if self.next_ns <= now_ns:
            self.next_ns += self.period_ns * (1 + (now_ns - self.next_ns) // self.period_ns)

    def jump(self, now_ns: int) -> None:
        """``_rcl_timer_time_jump`` after a ROS-time change to ``now_ns``: a jump back past the last call restarts
        the timer one period later; any other change leaves it (ready when its due time has passed)."""
        if now_ns < self.last_ns:
            self.last_ns, self.next_ns = now_ns, now_ns + self.period_ns


def _compatible(pub: QoS, sub: QoS) -> bool:
    """ROS's request/offer rule for the two policies we use."""
    return (pub.reliable or not sub.reliable) and (pub.transient_local or not sub.transient_local)


class _Publisher(Publisher):
    def __init__(self, graph: LockstepGraph, topic: _Topic, qos: QoS, node: str):
        self._graph, self._topic, self._qos, self._node = graph, topic, qos, node

    def publish(self, msg) -> None:
        self._graph._publish(self._topic, self._qos, msg, self._node, id(self))

    def subscription_count(self) -> int:
        # rclpy's TimeSource subscribes every use_sim_time node to /clock; the lockstep host drives their
        # clocks itself, so it counts them the same way.
        clock_users = len(self._graph.sim_time_nodes) if self._topic.name == CLOCK_TOPIC else 0
        return len(self._topic.subscriptions) + clock_users

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        # Delivery happens when the graph settles, never while a callback waits, so there is nothing to wait
        # for: acknowledged means none of this publisher's messages is still queued.
        return not any(item[3] == id(self) for item in self._graph._queue)


class LockstepHost(NodeHost):
    """One node's view of the lockstep graph."""

    def __init__(self, graph: LockstepGraph, name: str, params, use_sim_time: bool):
        self._graph = graph
        self.name = name
        self.params = params
        self.use_sim_time = use_sim_time
        self.logger = logging.getLogger(f'lilo.{name}')

    def create_publisher(self, topic, msgtype, qos):
        t = self._graph._topic(topic, msgtype)
        for sub in t.subscriptions:
            self._graph._check_qos(t, qos, sub.qos)
        t.publisher_qos.append(qos)
        t.publishers.append(self.name)
        return _Publisher(self._graph, t, qos, self.name)

    def create_subscription(self, topic, msgtype, callback, qos):
        t = self._graph._topic(topic, msgtype)
        for pub in t.publisher_qos:
            self._graph._check_qos(t, pub, qos)
        sub = _Subscription(self.name, callback, qos)
        t.subscriptions.append(sub)
        if qos.transient_local:
            kept = sorted(item for _qos, items in t.latched.values() for item in items)
            for _seq, msg in kept[-qos.depth :]:
                self._graph._queue.append((t, msg, [sub], None))

    def create_service(self, name, srvtype, callback):
        message_class(srvtype + '_Request')
        if name in self._graph._services:
            raise ConfigError(f'service {name} is already offered by {self._graph._services[name][2]}')
        self._graph._services[name] = (srvtype, callback, self.name)

    def create_timer(self, period_s, callback, *, steady=False):
        if period_s <= 0:
            raise ConfigError(f'{self.name}: timer period must be positive, got {period_s}')
        period_ns = int(round(period_s * 1e9))
        on_sim = self.use_sim_time and not steady
        start = self._graph.ros_time_ns if on_sim else self._graph.steady_ns
        self._graph._timers.append(
            _Timer(self.name, period_ns, callback, on_sim, start, start + period_ns, len(self._graph._timers))
        )

    def now_us(self):
        return (self._graph.ros_time_ns if self.use_sim_time else self._graph.steady_ns) // 1000

    def steady_s(self):
        return self._graph.steady_ns * 1e-9

    def wall_us(self):
        # The graph's own steady clock stands in for the system clock: a run stays reproducible.
        return self._graph.steady_ns // 1000

    def request_shutdown(self, reason, *, failed=False):
        (self.logger.error if failed else self.logger.info)('shutdown requested: %s', reason)
        self._graph.shutdown_reason = reason
        self._graph.failed = failed


class LockstepGraph:
    """A deterministic in-process graph. Add nodes, then :meth:`spin` until a node requests shutdown."""

    def __init__(self):
        self.steady_ns = 0
        self.ros_time_ns = 0
        self.shutdown_reason: str | None = None
        self.failed = False  # the shutdown was a failure (request_shutdown(..., failed=True))
        self.nodes: dict[str, LiloNode] = {}
        self.sim_time_nodes: set[str] = set()
        self._topics: dict[str, _Topic] = {}
        self._services: dict[str, tuple[str, Callable, str]] = {}
        self._timers: list[_Timer] = []
        self._queue: deque = deque()
        self._latched_seq = 0  # publication order of latched samples across writers
        self._taps: list[Callable[[str, str, Any, int, QoS], None]] = []

    # --- building ---------------------------------------------------------------------------------

    def add_node(
        self, node_cls: type[LiloNode], overrides: dict[str, Any] | None = None, param_file: str | Path | None = None
    ) -> LiloNode:
        """Instantiate ``node_cls`` with its package's param file (or ``param_file``) plus ``overrides``.

        ``use_sim_time`` comes from the same values, as on ROS (default false)."""
        if node_cls.NAME in self.nodes:
            raise ConfigError(f'node {node_cls.NAME} is already in the graph')
        if param_file is None and not node_cls.PACKAGE:
            values = {}  # a node outside any package (tests, tools) takes only its overrides
        else:
            path = Path(param_file or package_config_file(node_cls.PACKAGE, node_cls.param_file_name()))
            values = load_param_file(path, node_cls.NAME)
        values.update(overrides or {})
        params = resolve_parameters(node_cls.PARAMETERS, values, node_cls.NAME)
        host = LockstepHost(self, node_cls.NAME, params, bool(values.get('use_sim_time', False)))
        if host.use_sim_time:
            self.sim_time_nodes.add(node_cls.NAME)
        try:
            node = node_cls(host)
        except Exception as err:
            raise NodeDied(node_cls.NAME, err) from err
        self.nodes[node_cls.NAME] = node
        self._settle()
        return node

    def tap(self, callback: Callable[[str, str, Any, int, QoS], None]) -> None:
        """Call ``callback(topic, msgtype, msg, steady_ns, qos)`` on every publication (the bag recorder).

        Steady time plays the part of the receive (system) time ``ros2 bag record`` stamps messages with.
        Like a transient-local subscriber, a new tap first receives the latched messages already published."""
        self._taps.append(callback)
        for topic in self._topics.values():
            for qos, items in topic.latched.values():
                for _seq, msg in items:
                    callback(topic.name, topic.msgtype, msg, self.steady_ns, qos)

    def topics(self) -> dict[str, str]:
        return {name: t.msgtype for name, t in self._topics.items()}

    def endpoints(self, node: str) -> dict[str, set[str]]:
        """What ``node`` publishes, subscribes to and serves (``ros2 node info``): the graph's wiring."""
        return {
            'publishes': {n for n, t in self._topics.items() if node in t.publishers},
            'subscribes': {n for n, t in self._topics.items() if any(s.node == node for s in t.subscriptions)},
            'services': {n for n, (_type, _cb, owner) in self._services.items() if owner == node},
        }

    # --- running ----------------------------------------------------------------------------------

    def publish(self, topic: str, msgtype: str, msg, qos: QoS) -> None:
        """Publish from outside any node (bag replay, tests)."""
        self.publish_burst([(topic, msgtype, msg, qos)])

    def publish_burst(self, items) -> None:
        """Publish ``(topic, msgtype, msg, qos)`` items as one callback would: all queued, then delivered in
        order, the sim-time timers a ``/clock`` among them makes ready firing right after it (module doc). Bag
        replay sends each simulator tick this way, so a node meets the tick as on the live graph."""
        for topic, msgtype, msg, qos in items:
            self._publish(self._topic(topic, msgtype), qos, msg, 'lockstep', None)
        self._settle()

    def call_service(self, name: str, request):
        if name not in self._services:
            raise ConfigError(f'no node offers service {name}; offered: {sorted(self._services)}')
        srvtype, callback, node = self._services[name]
        response = self._guard(node, callback, request)
        self._settle()
        return response

    def spin_once(self) -> bool:
        """Advance steady time to the next steady timer and fire it; False when nothing is scheduled."""
        steady = [t for t in self._timers if not t.on_sim_time]
        if not steady or self.shutdown_reason is not None:
            return False
        due_ns = min(t.next_ns for t in steady)
        self.steady_ns = max(self.steady_ns, due_ns)
        for timer in sorted((t for t in steady if t.next_ns <= self.steady_ns), key=lambda t: t.order):
            timer.call(self.steady_ns)
            self._guard(timer.node, timer.callback)
            self._settle()
        return True

    def spin(self, max_steady_s: float | None = None) -> str | None:
        """Run until a node requests shutdown (returns its reason) or ``max_steady_s`` of steady time."""
        limit = None if max_steady_s is None else self.steady_ns + int(max_steady_s * 1e9)
        while self.shutdown_reason is None and (limit is None or self.steady_ns < limit):
            if not self.spin_once():
                break
        return self.shutdown_reason

    def close(self) -> None:
        for node in reversed(list(self.nodes.values())):
            node.close()

    # --- internals --------------------------------------------------------------------------------

    def _topic(self, name: str, msgtype: str) -> _Topic:
        message_class(msgtype)
        topic = self._topics.setdefault(name, _Topic(name, msgtype))
        if topic.msgtype != msgtype:
            raise ConfigError(f'topic {name} has type {topic.msgtype}, not {msgtype}')
        return topic

    @staticmethod
    def _check_qos(topic: _Topic, pub: QoS, sub: QoS) -> None:
        if not _compatible(pub, sub):
            raise ConfigError(
                f'topic {topic.name}: publisher QoS ({pub.describe()}) does not match '
                f'subscription QoS ({sub.describe()})'
            )

    def _publish(self, topic: _Topic, qos: QoS, msg, node: str, publisher: int | None) -> None:
        if getattr(msg, '__msgtype__', None) != topic.msgtype:
            raise ConfigError(
                f'{node} published {getattr(msg, "__msgtype__", type(msg).__name__)} '
                f'on {topic.name}, which has type {topic.msgtype}'
            )
        if qos.transient_local:
            kept = topic.latched.setdefault(publisher, (qos, deque(maxlen=qos.depth)))[1]
            self._latched_seq += 1
            kept.append((self._latched_seq, msg))
        for tap in self._taps:
            tap(topic.name, topic.msgtype, msg, self.steady_ns, qos)
        self._queue.append((topic, msg, None, publisher))

    def _guard(self, node: str, callback, *args):
        try:
            return callback(*args)
        except NodeDied:
            raise
        except Exception as err:
            raise NodeDied(node, err) from err

    def _settle(self) -> None:
        """Deliver the queue; after each ``/clock``, fire the sim-time timers it made ready (module doc)."""
        while self._queue:
            topic, msg, only, _publisher = self._queue.popleft()
            clock = topic.name == CLOCK_TOPIC
            if clock:
                self._set_ros_time(time_us_of(msg.clock) * 1000)
            for sub in only or list(topic.subscriptions):
                self._guard(sub.node, sub.callback, msg)
            if clock:
                for timer in [t for t in self._timers if t.on_sim_time and t.next_ns <= self.ros_time_ns]:
                    timer.call(self.ros_time_ns)
                    self._guard(timer.node, timer.callback)

    def _set_ros_time(self, now_ns: int) -> None:
        if now_ns != self.ros_time_ns:
            self.ros_time_ns = now_ns
            for timer in self._timers:
                if timer.on_sim_time:
                    timer.jump(now_ns)
