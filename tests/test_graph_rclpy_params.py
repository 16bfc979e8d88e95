"""The rclpy host against a stand-in for the few rclpy pieces it touches (the real rclpy and Fast DDS:
tests/test_graph_dds_nodes.py): every schema parameter is declared typed, ranged and read-only without a
default, a value missing from the param file is refused with its name, unknown param-file keys are refused as
on the lockstep host, a value out of its descriptor's range (refused by rclpy at declaration) is the same clean
ConfigError, and the process spins one SingleThreadedExecutor and destroys its node even when close() raises."""

import sys
import types
from enum import Enum
from typing import ClassVar

import pytest
import yaml

from lilo_common.errors import ConfigError
from lilo_common.runtime.host import LiloNode
from lilo_common.runtime.parameters import load_param_file, package_config_file


class ParameterUninitializedException(Exception):
    pass


class InvalidParameterTypeException(Exception):
    pass


class InvalidParameterValueException(Exception):
    pass


class FakeNode:
    """Like rclpy's Node for declare_parameter(name, Parameter.Type, descriptor) + get_parameter."""

    overrides: ClassVar[dict] = {}
    events: ClassVar[list] = []

    def __init__(self, name=''):
        self.declared = {}
        self.name = name

    def get_logger(self):
        return types.SimpleNamespace(info=lambda m: None, warning=lambda m: None, error=lambda m: None)

    def destroy_node(self):
        self.events.append(('destroy_node', self.name))

    def declare_parameter(self, name, kind, descriptor):
        value = self.overrides.get(name)
        expected = {'BOOL': bool, 'INTEGER': int, 'DOUBLE': float, 'STRING': str}[kind.name]
        if value is not None and type(value) is not expected:
            raise InvalidParameterTypeException(f'{name}: {value!r}')
        # like rclpy, the descriptor's range applies at declaration
        for bounds in getattr(descriptor, 'floating_point_range', []) + getattr(descriptor, 'integer_range', []):
            if value is not None and not bounds.from_value <= value <= bounds.to_value:
                raise InvalidParameterValueException(f'{name} out of range: {value!r}')
        self.declared[name] = (kind, descriptor)

    def get_parameter(self, name):
        if name not in self.overrides:
            raise ParameterUninitializedException(name)
        return types.SimpleNamespace(value=self.overrides[name])


class FakeExecutor:
    def add_node(self, node):
        FakeNode.events.append(('add_node', node.name))

    def spin_once(self, timeout_sec=None):
        FakeNode.events.append(('spin_once', timeout_sec))

    def shutdown(self):
        FakeNode.events.append(('executor_shutdown',))


@pytest.fixture()
def fake_rclpy(monkeypatch):
    Type = Enum('Type', 'BOOL INTEGER DOUBLE STRING')
    modules = {
        'rclpy': types.ModuleType('rclpy'),
        'rclpy.exceptions': types.SimpleNamespace(
            ParameterUninitializedException=ParameterUninitializedException,
            InvalidParameterTypeException=InvalidParameterTypeException,
            InvalidParameterValueException=InvalidParameterValueException,
        ),
        'rclpy.parameter': types.SimpleNamespace(Parameter=types.SimpleNamespace(Type=Type)),
        'rcl_interfaces': types.ModuleType('rcl_interfaces'),
        'rcl_interfaces.msg': types.SimpleNamespace(
            ParameterDescriptor=types.SimpleNamespace,
            FloatingPointRange=types.SimpleNamespace,
            IntegerRange=types.SimpleNamespace,
        ),
        'rclpy.node': types.SimpleNamespace(Node=FakeNode),
        'rclpy.executors': types.SimpleNamespace(
            SingleThreadedExecutor=FakeExecutor, ExternalShutdownException=type('ExternalShutdown', (Exception,), {})
        ),
    }
    modules['rclpy'].init = lambda args=None: FakeNode.events.append(('init', args))
    modules['rclpy'].ok = lambda: True
    modules['rclpy'].try_shutdown = lambda: FakeNode.events.append(('try_shutdown',))
    FakeNode.events = []
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    return Type


def planner_values():
    from lilo_planner.planner_node import PlannerNode

    path = package_config_file(PlannerNode.PACKAGE, PlannerNode.param_file_name())
    return PlannerNode, {k: v for k, v in load_param_file(path, PlannerNode.NAME).items() if k != 'use_sim_time'}


def test_declares_every_parameter_typed_and_read_only(fake_rclpy):
    from lilo_common.runtime.rclpy_host import declare_parameters

    cls, values = planner_values()
    node = FakeNode()
    node.overrides = values
    params = declare_parameters(node, cls)
    assert params.as_dict() == values
    assert {n: k.name for n, (k, _) in node.declared.items()} == {
        'variant': 'STRING',
        'rate_hz': 'DOUBLE',
        'behavior': 'STRING',
        'publish_proposals': 'BOOL',
        'decision_period_s': 'DOUBLE',
    }
    assert all(d.read_only and d.description for _, d in node.declared.values())


def test_missing_wrongly_typed_and_out_of_range_values_are_refused_by_name(fake_rclpy):
    from lilo_common.runtime.rclpy_host import declare_parameters

    cls, values = planner_values()
    node = FakeNode()
    node.overrides = {k: v for k, v in values.items() if k != 'rate_hz'}
    with pytest.raises(ConfigError, match=r"\['rate_hz'\] missing; pass the param file"):
        declare_parameters(node, cls)
    node = FakeNode()
    node.overrides = {**values, 'rate_hz': 10}
    with pytest.raises(ConfigError, match="'rate_hz' must be of type float"):
        declare_parameters(node, cls)
    node = FakeNode()
    node.overrides = {**values, 'rate_hz': 500.0}
    with pytest.raises(ConfigError, match=r"'rate_hz' is outside its range \[0\.5, 50\.0\] \(rclpy: rate_hz out"):
        declare_parameters(node, cls)


def test_every_node_param_file_satisfies_its_schema():
    from lilo_common.runtime.parameters import resolve_parameters
    from lilo_encoder.encoder_node import EncoderNode
    from lilo_perception.perception_node import PerceptionNode
    from lilo_planner.planner_node import PlannerNode
    from lilo_sim_bridge.sim_bridge_node import SimBridgeNode

    for cls in (SimBridgeNode, PerceptionNode, EncoderNode, PlannerNode):
        path = package_config_file(cls.PACKAGE, cls.param_file_name())
        values = load_param_file(path, cls.NAME)
        resolve_parameters(cls.PARAMETERS, values, cls.NAME)
        # the clock source runs on wall time, every other node on /clock
        assert values['use_sim_time'] is (cls is not SimBridgeNode), cls.NAME
        assert set(yaml.safe_load(path.read_text())) == {cls.NAME}


def test_descriptors_carry_the_schema_ranges(fake_rclpy):
    from lilo_common.runtime.rclpy_host import declare_parameters
    from lilo_sim_bridge.sim_bridge_node import SimBridgeNode

    cls, values = planner_values()
    node = FakeNode()
    node.overrides = values
    declare_parameters(node, cls)
    rate = node.declared['rate_hz'][1].floating_point_range[0]
    assert (rate.from_value, rate.to_value, rate.step) == (0.5, 50.0, 0.0)
    assert 'pdm_closed_faithful' in node.declared['variant'][1].additional_constraints
    assert not hasattr(node.declared['behavior'][1], 'floating_point_range')
    per_type = next(s for s in SimBridgeNode.PARAMETERS if s.name == 'per_type')
    from lilo_common.runtime.rclpy_host import parameter_descriptor

    ranged = parameter_descriptor(per_type).integer_range[0]
    assert (ranged.from_value, ranged.to_value) == (0, 2**63 - 1)


def test_unknown_param_file_keys_are_refused_like_on_the_lockstep_host(fake_rclpy, tmp_path):
    from lilo_common.runtime.rclpy_host import params_files, refuse_unknown_parameters

    cls, values = planner_values()
    good = tmp_path / 'planner.yaml'
    good.write_text(yaml.safe_dump({cls.NAME: {'ros__parameters': {**values, 'use_sim_time': True}}}))
    other = tmp_path / 'other.yaml'
    other.write_text(yaml.safe_dump({'sim_bridge_node': {'ros__parameters': {'split': 'val14'}}}))
    args = ['planner_node', '--ros-args', '--params-file', str(good), '-p', 'x:=1', '--params-file', str(other)]
    assert params_files(args) == [str(good), str(other)]
    refuse_unknown_parameters(cls, args)  # the other node's section is not ours to judge
    bad = tmp_path / 'bad.yaml'
    bad.write_text(yaml.safe_dump({'/**': {'ros__parameters': {'rate_hz_typo': 10.0}}}))
    with pytest.raises(ConfigError, match=r"bad.yaml sets unknown parameter\(s\) \['rate_hz_typo'\]"):
        refuse_unknown_parameters(cls, ['--ros-args', '--params-file', str(bad)])


class Failing(LiloNode):
    """Asks to stop at once; its close() raises."""

    NAME = 'failing_node'

    def __init__(self, host):
        super().__init__(host)
        host.request_shutdown('test')

    def close(self):
        FakeNode.events.append(('close',))
        raise RuntimeError('close failed')


def test_one_executor_spins_and_the_node_is_destroyed_even_when_close_raises(fake_rclpy):
    from lilo_common.runtime.rclpy_host import run_node

    with pytest.raises(RuntimeError, match='close failed'):
        run_node(Failing, ['failing_node'])
    names = [e[0] for e in FakeNode.events]
    assert names == ['init', 'add_node', 'close', 'executor_shutdown', 'destroy_node', 'try_shutdown']


class GivingUp(LiloNode):
    """Stops the run as a failure at once (as sim_bridge does when the graph never becomes ready)."""

    NAME = 'giving_up_node'

    def __init__(self, host):
        super().__init__(host)
        host.request_shutdown('graph not ready: planner_node', failed=True)


def test_a_failed_shutdown_exits_non_zero_and_says_why(fake_rclpy, capsys):
    from lilo_common.runtime.rclpy_host import run_node

    assert run_node(GivingUp, ['giving_up_node']) == 1
    assert 'giving_up_node: error: graph not ready: planner_node' in capsys.readouterr().err


class Done(LiloNode):
    NAME = 'done_node'

    def __init__(self, host):
        super().__init__(host)
        host.request_shutdown('all 1 scenario(s) done')


def test_a_finished_run_exits_zero(fake_rclpy):
    from lilo_common.runtime.rclpy_host import run_node

    assert run_node(Done, ['done_node']) == 0


class Idle(LiloNode):
    NAME = 'idle_node'


class LateSignalExecutor(FakeExecutor):
    """SIGINT's handler shuts the context down after run_node's rclpy.ok() and before the wait set is built;
    rcl then refuses the dead context (ros2/rclpy#398), as the DDS SIGINT test once hit."""

    def spin_once(self, timeout_sec=None):
        super().spin_once(timeout_sec)
        sys.modules['rclpy'].ok = lambda: False
        raise RuntimeError('failed to initialize wait set: the given context is not valid')


def test_a_sigint_landing_inside_the_wait_is_the_shutdown_asked_for(fake_rclpy, monkeypatch):
    from lilo_common.runtime.rclpy_host import run_node

    monkeypatch.setattr(sys.modules['rclpy.executors'], 'SingleThreadedExecutor', LateSignalExecutor)
    assert run_node(Idle, ['idle_node']) == 0
    assert [e[0] for e in FakeNode.events][-4:] == ['spin_once', 'executor_shutdown', 'destroy_node', 'try_shutdown']


def test_an_executor_error_on_a_live_context_still_raises(fake_rclpy, monkeypatch):
    from lilo_common.runtime.rclpy_host import run_node

    class Broken(FakeExecutor):
        def spin_once(self, timeout_sec=None):
            raise RuntimeError('wait set broken')

    monkeypatch.setattr(sys.modules['rclpy.executors'], 'SingleThreadedExecutor', Broken)
    with pytest.raises(RuntimeError, match='wait set broken'):
        run_node(Idle, ['idle_node'])
    assert FakeNode.events[-1] == ('try_shutdown',)
