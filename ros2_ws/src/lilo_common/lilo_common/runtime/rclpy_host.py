"""The rclpy host: a LiloDriver node as a real ``rclpy.node.Node`` (``ros2 run <pkg> <node>``).

The only module besides the ``*_node.py`` mains that imports rclpy, and only inside functions, so that
importing it on a ROS-less machine is harmless. Nodes keep working with the typestore message classes:
publications go out as CDR bytes (``Publisher.publish`` accepts serialized messages), subscriptions are
created with ``raw=True`` and decoded by the typestore, and service requests/responses are converted
through ``rclpy.serialization``. Both sides encode from the same ``.msg`` files, so the values agree (the
bytes need not: Fast-CDR leaves alignment padding as it finds it, the typestore writes zeros).

Parameters: each one in the node's schema is declared with its ``Parameter.Type``, its range
(``FloatingPointRange``/``IntegerRange``, so ``ros2 param describe`` shows it) and no default (read
only), so a value missing from ``--params-file`` raises ``ParameterUninitializedException``, reported
with the parameter's name. rclpy applies the range inside ``declare_parameter`` and refuses an out-of-range
value there (``InvalidParameterValueException``): that becomes the same ConfigError, naming the node, the
parameter, its range and rclpy's reason. Types and ranges are then checked by the same
:func:`~lilo_common.runtime.parameters.resolve_parameters` the lockstep host uses. rclpy ignores keys of a
param file that no one declares; like the lockstep host, this host refuses them (a misspelt key would
otherwise silently leave its parameter at the file's other value).

Spinning: one ``SingleThreadedExecutor`` per process; the node's ``close()`` and ``destroy_node()`` run on
every exit path, ``destroy_node`` even when ``close`` raises. The exit status is 0 when the node asked to stop
(or on SIGINT), 1 when it asked to stop as a failure (``request_shutdown(..., failed=True)``: sim_bridge's graph
never became ready, or its last result was never acknowledged), 2 on a configuration or data error.
"""

from __future__ import annotations

import importlib
import sys
import time

from lilo_common.errors import ConfigError, LiloError
from lilo_common.messages.typestore import deserialize, serialize
from lilo_common.runtime.host import LiloNode, NodeHost, Publisher, QoS
from lilo_common.runtime.parameters import HOST_PARAMETERS, Parameters, load_param_file, resolve_parameters

ROS_UNAVAILABLE = (
    'rclpy is not importable here (no ROS 2 Jazzy environment sourced). Run the graph in one '
    'process instead: scripts/bringup.sh --inprocess --data DIR --split SPLIT --per-type N, or '
    'source /opt/ros/jazzy/setup.bash and install/setup.bash and use ros2 run.'
)


def rclpy_available() -> bool:
    try:
        importlib.import_module('rclpy')
    except ImportError:
        return False
    return True


def ros_class(typename: str):
    """The rclpy class for ``pkg/msg/Name`` or ``pkg/srv/Name`` (from the package's generated module)."""
    package, kind, name = typename.split('/')
    try:
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ImportError, AttributeError):
        raise ConfigError(
            f'ROS interface {typename} is not built; colcon build lilo_msgs and source install/setup.bash'
        ) from None


def ros_qos(qos: QoS):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local else DurabilityPolicy.VOLATILE,
    )


class _RclpyPublisher(Publisher):
    def __init__(self, publisher, msgtype: str):
        self._publisher, self._msgtype = publisher, msgtype

    def publish(self, msg) -> None:
        self._publisher.publish(serialize(msg, self._msgtype))

    def subscription_count(self) -> int:
        return self._publisher.get_subscription_count()

    def wait_for_all_acked(self, timeout_s: float) -> bool:
        from rclpy.duration import Duration

        return self._publisher.wait_for_all_acked(Duration(nanoseconds=int(timeout_s * 1e9)))


def parameter_descriptor(spec):
    """The ``ParameterDescriptor`` of one schema parameter: read only, described, and ranged when bounded."""
    from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

    descriptor = ParameterDescriptor(description=spec.description, read_only=True)
    if spec.choices:
        descriptor.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    if spec.type in (int, float) and (spec.minimum is not None or spec.maximum is not None):
        # ROS ranges are closed on both ends; an open end becomes the type's extreme.
        if spec.type is int:
            low = int(spec.minimum) if spec.minimum is not None else -(2**63)
            high = int(spec.maximum) if spec.maximum is not None else 2**63 - 1
            descriptor.integer_range = [IntegerRange(from_value=low, to_value=high, step=0)]
        else:
            low = float(spec.minimum) if spec.minimum is not None else -sys.float_info.max
            high = float(spec.maximum) if spec.maximum is not None else sys.float_info.max
            descriptor.floating_point_range = [FloatingPointRange(from_value=low, to_value=high, step=0.0)]
    return descriptor


def params_files(args: list[str] | None) -> list[str]:
    """The ``--params-file`` paths among the ROS arguments of ``args`` (in order)."""
    args = list(args or [])
    files, in_ros = [], False
    for i, arg in enumerate(args):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file' and i + 1 < len(args):
            files.append(args[i + 1])
    return files


def refuse_unknown_parameters(node_cls: type[LiloNode], args: list[str] | None) -> None:
    """ConfigError naming the file and key when a ``--params-file`` sets a parameter the node lacks."""
    known = {s.name for s in node_cls.PARAMETERS} | set(HOST_PARAMETERS)
    for path in params_files(args):
        try:
            values = load_param_file(path, node_cls.NAME)
        except ConfigError as err:
            if 'has no ros__parameters for node' in str(err):
                continue  # a file for other nodes only
            raise
        unknown = sorted(set(values) - known)
        if unknown:
            raise ConfigError(
                f'{node_cls.NAME}: parameter file {path} sets unknown parameter(s) {unknown}; known: {sorted(known)}'
            )


def declare_parameters(ros_node, node_cls: type[LiloNode]) -> Parameters:
    """Declare the node's schema on ``ros_node`` and read it back validated."""
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
        ParameterUninitializedException,
    )
    from rclpy.parameter import Parameter

    types = {
        bool: Parameter.Type.BOOL,
        int: Parameter.Type.INTEGER,
        float: Parameter.Type.DOUBLE,
        str: Parameter.Type.STRING,
    }
    values, missing = {}, []
    for spec in node_cls.PARAMETERS:
        try:
            ros_node.declare_parameter(spec.name, types[spec.type], parameter_descriptor(spec))
            values[spec.name] = ros_node.get_parameter(spec.name).value
        except ParameterUninitializedException:
            missing.append(spec.name)
        except InvalidParameterTypeException as err:
            raise ConfigError(
                f'{node_cls.NAME}: parameter {spec.name!r} must be of type {spec.type.__name__}: {err}'
            ) from None
        except InvalidParameterValueException as err:
            raise ConfigError(
                f'{node_cls.NAME}: parameter {spec.name!r} is outside its range '
                f'[{spec.minimum}, {spec.maximum}] (rclpy: {err})'
            ) from None
    if missing:
        raise ConfigError(
            f'{node_cls.NAME}: parameter(s) {missing} missing; pass the param file with '
            f'--ros-args --params-file <share>/{node_cls.PACKAGE}/config/{node_cls.param_file_name()}'
        )
    return resolve_parameters(node_cls.PARAMETERS, values, node_cls.NAME)


class RclpyHost(NodeHost):
    """One LiloDriver node inside one rclpy node."""

    def __init__(self, node_cls: type[LiloNode]):
        from rclpy.node import Node

        self.ros_node = Node(node_cls.NAME)
        self.name = node_cls.NAME
        self.logger = _RosLogger(self.ros_node.get_logger())
        self.shutdown_reason: str | None = None
        self.failed = False
        try:
            self.params = declare_parameters(self.ros_node, node_cls)
            self.node = node_cls(self)
        except BaseException:
            self.ros_node.destroy_node()
            raise

    def create_publisher(self, topic, msgtype, qos):
        return _RclpyPublisher(self.ros_node.create_publisher(ros_class(msgtype), topic, ros_qos(qos)), msgtype)

    def create_subscription(self, topic, msgtype, callback, qos):
        # A node's own subscriptions (LiloNode.subscribe) decode raw CDR inside their error policy.
        handler = callback if getattr(callback, 'takes_raw', False) else lambda raw: callback(deserialize(raw, msgtype))
        self.ros_node.create_subscription(ros_class(msgtype), topic, handler, ros_qos(qos), raw=True)

    def create_service(self, name, srvtype, callback):
        from rclpy.serialization import deserialize_message, serialize_message

        srv = ros_class(srvtype)

        def handle(request, response):
            ours = callback(deserialize(serialize_message(request), srvtype + '_Request'))
            return deserialize_message(serialize(ours, srvtype + '_Response'), srv.Response)

        self.ros_node.create_service(srv, name, handle)

    def create_timer(self, period_s, callback, *, steady=False):
        clock = None
        if steady:
            from rclpy.clock import Clock, ClockType

            clock = Clock(clock_type=ClockType.STEADY_TIME)
        self.ros_node.create_timer(period_s, callback, clock=clock)

    def now_us(self):
        return self.ros_node.get_clock().now().nanoseconds // 1000

    def steady_s(self):
        return time.monotonic()

    def wall_us(self):
        return time.time_ns() // 1000

    def request_shutdown(self, reason, *, failed=False):
        (self.logger.error if failed else self.logger.info)('shutdown requested: %s', reason)
        self.shutdown_reason = reason
        self.failed = failed


class _RosLogger:
    """``logging``-style calls (``%`` arguments) onto rclpy's logger."""

    def __init__(self, logger):
        self._logger = logger

    def _fmt(self, msg, args):
        return msg % args if args else msg

    def debug(self, msg, *args):
        self._logger.debug(self._fmt(msg, args))

    def info(self, msg, *args):
        self._logger.info(self._fmt(msg, args))

    def warning(self, msg, *args):
        self._logger.warning(self._fmt(msg, args))

    def error(self, msg, *args):
        self._logger.error(self._fmt(msg, args))


def run_node(node_cls: type[LiloNode], args: list[str] | None = None) -> int:
    """Spin one node with the Jazzy shutdown pattern on one SingleThreadedExecutor; the process exit code."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor

    rclpy.init(args=args)
    host = None
    executor = None
    code = 0
    try:
        refuse_unknown_parameters(node_cls, args)
        host = RclpyHost(node_cls)
        executor = SingleThreadedExecutor()
        executor.add_node(host.ros_node)
        while rclpy.ok() and host.shutdown_reason is None:
            try:
                executor.spin_once(timeout_sec=0.1)
            except RuntimeError:
                # SIGINT's handler shuts the context down from another thread: between the executor's check and
                # its wait set, rcl then refuses the dead context (RCLError; ros2/rclpy#398, ros2/ros2cli#854).
                # That is the shutdown asked for, not a failure.
                if rclpy.ok():
                    raise
        if host.failed:
            print(f'{node_cls.NAME}: error: {host.shutdown_reason}', file=sys.stderr)
            code = 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except LiloError as err:
        print(f'{node_cls.NAME}: error: {err}', file=sys.stderr)
        code = 2
    finally:
        try:
            if host is not None:
                try:
                    host.node.close()
                finally:
                    if executor is not None:
                        executor.shutdown()
                    host.ros_node.destroy_node()
        finally:
            rclpy.try_shutdown()
    return code


def main_for(node_cls: type[LiloNode], argv: list[str] | None = None) -> int:
    """What each ``*_node.py`` main does: run under rclpy when it is importable, else explain the way out."""
    if not rclpy_available():
        print(f'{node_cls.NAME}: {ROS_UNAVAILABLE}', file=sys.stderr)
        return 2
    return run_node(node_cls, sys.argv if argv is None else argv)


class GraphProbe:
    """A plain rclpy node that looks at a running graph from outside: who has which endpoints with which QoS,
    the nodes' parameters and descriptors (their parameter services), readiness announcements, and any
    topic's messages. The real-DDS tests (tests/test_graph_dds_*.py) and ``lilo bench graph --rclpy`` use it;
    it has its own rclpy context, so it never touches a node's. Use as a context manager."""

    def __init__(self, name: str):
        self.name = name
        self._snapshot = None
        self._stable_since = 0.0
        self._ready: dict[str, str] = {}
        self._ready_sub = None

    def __enter__(self) -> GraphProbe:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self._context = rclpy.Context()
        rclpy.init(args=[], context=self._context)
        self.node = rclpy.create_node(self.name, context=self._context)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self.node)
        return self

    def __exit__(self, *exc) -> None:
        self._executor.shutdown()
        self.node.destroy_node()
        self._context.try_shutdown()

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while (left := end - time.monotonic()) > 0:
            self._executor.spin_once(timeout_sec=min(left, 0.05))

    def node_names(self) -> set[str]:
        return set(self.node.get_node_names())

    def endpoints(self, node: str) -> dict[str, set[str]]:
        """What ``node`` publishes, subscribes to and serves, as discovered (``ros2 node info``)."""
        ns = '/'
        return {
            'publishes': {t for t, _ in self.node.get_publisher_names_and_types_by_node(node, ns)},
            'subscribes': {t for t, _ in self.node.get_subscriber_names_and_types_by_node(node, ns)},
            'services': self.services(node),
        }

    def services(self, node: str) -> set[str]:
        return {s for s, _ in self.node.get_service_names_and_types_by_node(node, '/')}

    def settled(self, nodes: set[str], quiet_s: float = 1.0) -> bool:
        """Whether the endpoints of ``nodes`` stayed the same for ``quiet_s`` (discovery arrives piecewise)."""
        snapshot = {n: self.endpoints(n) for n in sorted(nodes)}
        now = time.monotonic()
        if snapshot != self._snapshot:
            self._snapshot, self._stable_since = snapshot, now
            return False
        return now - self._stable_since >= quiet_s

    def publishers(self, topic: str) -> set[str]:
        return {e.node_name for e in self.node.get_publishers_info_by_topic(topic)}

    def qos(self, topic: str, node: str) -> list[tuple[bool, bool]]:
        """(reliable, transient_local) of each of ``node``'s endpoints on ``topic`` (the policies discovery
        carries; the history depth of a remote endpoint is not among them)."""
        from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

        infos = [*self.node.get_publishers_info_by_topic(topic), *self.node.get_subscriptions_info_by_topic(topic)]
        return [
            (
                e.qos_profile.reliability == ReliabilityPolicy.RELIABLE,
                e.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL,
            )
            for e in infos
            if e.node_name == node
        ]

    def _call(self, srv_type, name: str, request, timeout_s: float = 60.0):
        client = self.node.create_client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout_s):
                raise LiloError(f'service {name} is not available after {timeout_s:.0f} s')
            future = client.call_async(request)
            end = time.monotonic() + timeout_s
            while not future.done():
                if time.monotonic() > end:
                    raise LiloError(f'service {name} did not answer in {timeout_s:.0f} s')
                self._executor.spin_once(timeout_sec=0.05)
            return future.result()
        finally:
            self.node.destroy_client(client)

    def parameters(self, node: str, names: list[str]) -> dict:
        """The values of ``node``'s parameters ``names`` (its ``get_parameters`` service)."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        response = self._call(GetParameters, f'/{node}/get_parameters', GetParameters.Request(names=names))
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}

    def ranges(self, node: str, names: list[str]) -> list[tuple[bool, float | None, float | None]]:
        """(read_only, range start, range end) of each parameter (its ``describe_parameters`` service)."""
        from rcl_interfaces.srv import DescribeParameters

        response = self._call(
            DescribeParameters, f'/{node}/describe_parameters', DescribeParameters.Request(names=names)
        )
        out = []
        for d in response.descriptors:
            bounds = d.floating_point_range or d.integer_range
            low, high = (bounds[0].from_value, bounds[0].to_value) if bounds else (None, None)
            out.append((d.read_only, low, high))
        return out

    def subscribe(self, topic, callback) -> None:
        """``callback(msg)`` with the typestore message of each sample of ``topic`` (a topics.Topic)."""
        self.node.create_subscription(
            ros_class(topic.msgtype),
            topic.name,
            lambda raw: callback(deserialize(raw, topic.msgtype)),
            ros_qos(topic.qos),
            raw=True,
        )

    def ready_nodes(self, wait_s: float) -> set[str]:
        """The nodes that announced readiness on ``/lilo/graph/ready``, after ``wait_s`` for the latched samples.
        Read with a deep history: every node is one writer of this keyless topic."""
        from lilo_common.runtime import topics

        if self._ready_sub is None:
            deep = QoS(depth=100, reliable=True, transient_local=True)
            self._ready_sub = topics.Topic(topics.READY.name, topics.READY.msgtype, deep)
            self.subscribe(self._ready_sub, lambda msg: self._ready.__setitem__(msg.node, msg.scenario_token))
        self.spin(wait_s)
        return set(self._ready)
