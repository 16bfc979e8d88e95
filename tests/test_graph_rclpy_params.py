"""The rclpy host's parameter declaration, against a stand-in for the few rclpy pieces it touches (no ROS
here): every schema parameter is declared typed and read-only without a default, a value missing from the
param file is refused with its name, and the same range checks as on the lockstep host apply."""

import sys
import types
from enum import Enum
from typing import ClassVar

import pytest
import yaml

from lilo_common.errors import ConfigError
from lilo_common.runtime.parameters import load_param_file, package_config_file


class ParameterUninitializedException(Exception):
    pass


class InvalidParameterTypeException(Exception):
    pass


class FakeNode:
    """Like rclpy's Node for declare_parameter(name, Parameter.Type, descriptor) + get_parameter."""

    overrides: ClassVar[dict] = {}

    def __init__(self):
        self.declared = {}

    def declare_parameter(self, name, kind, descriptor):
        value = self.overrides.get(name)
        expected = {'BOOL': bool, 'INTEGER': int, 'DOUBLE': float, 'STRING': str}[kind.name]
        if value is not None and type(value) is not expected:
            raise InvalidParameterTypeException(f'{name}: {value!r}')
        self.declared[name] = (kind, descriptor)

    def get_parameter(self, name):
        if name not in self.overrides:
            raise ParameterUninitializedException(name)
        return types.SimpleNamespace(value=self.overrides[name])


@pytest.fixture()
def fake_rclpy(monkeypatch):
    Type = Enum('Type', 'BOOL INTEGER DOUBLE STRING')
    modules = {
        'rclpy': types.ModuleType('rclpy'),
        'rclpy.exceptions': types.SimpleNamespace(
            ParameterUninitializedException=ParameterUninitializedException,
            InvalidParameterTypeException=InvalidParameterTypeException,
        ),
        'rclpy.parameter': types.SimpleNamespace(Parameter=types.SimpleNamespace(Type=Type)),
        'rcl_interfaces': types.ModuleType('rcl_interfaces'),
        'rcl_interfaces.msg': types.SimpleNamespace(ParameterDescriptor=types.SimpleNamespace),
    }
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
    with pytest.raises(ConfigError, match=r"'rate_hz' = 500\.0 is above its maximum"):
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
