"""The rclpy host: a LiloDriver node as a real ``rclpy.node.Node`` (``ros2 run <pkg> <node>``).

The only module besides the ``*_node.py`` mains that imports rclpy, and only inside functions, so that
importing it on a ROS-less machine is harmless. Nodes keep working with the typestore message classes:
publications go out as CDR bytes (``Publisher.publish`` accepts serialized messages), subscriptions are
created with ``raw=True`` and decoded by the typestore, and service requests/responses are converted
through ``rclpy.serialization``. Both sides encode from the same ``.msg`` files, so the bytes agree.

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
            executor.spin_once(timeout_sec=0.1)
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

