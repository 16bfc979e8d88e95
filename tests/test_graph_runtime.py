"""The lockstep host's delivery and timer rules, typed parameters, and the bag recorder."""

import pytest
import yaml

from lilo_common.errors import ConfigError
from lilo_common.messages import codecs
from lilo_common.messages.typestore import make
from lilo_common.runtime.host import LATCHED, STREAM, LiloNode, QoS
from lilo_common.runtime.lockstep import LockstepGraph, NodeDied
from lilo_common.runtime.parameters import ParamSpec, load_param_file, resolve_parameters

STRING = 'std_msgs/msg/String'


def write_params(tmp_path, name, values):
    path = tmp_path / f'{name}.param.yaml'
    path.write_text(yaml.safe_dump({name: {'ros__parameters': values}}))
    return path


class Source(LiloNode):
    """The clock source: each steady tick publishes /clock (+0.1 s) and a stamped message."""

    NAME = 'source'
    PARAMETERS = (ParamSpec('period_s', float, 'tick', minimum=0.001),)

    def __init__(self, host):
        super().__init__(host)
        self.t_us = 0
        self.clock = host.create_publisher('/clock', codecs.CLOCK, QoS(depth=1, reliable=False))
        self.out = host.create_publisher('/data', STRING, STREAM)
        self.latched = host.create_publisher('/latched', STRING, LATCHED)
        self.latched.publish(make(STRING, data='map'))
        self.got = []
        host.create_subscription('/reply', STRING, lambda m: self.got.append((self.t_us, m.data)), STREAM)
        host.create_timer(self.params.period_s, self.tick, steady=True)

    def tick(self):
        self.t_us += 100_000
        self.clock.publish(codecs.clock_msg(self.t_us))
        self.out.publish(make(STRING, data=f'frame {self.t_us}'))
        if self.t_us >= 500_000:
            self.host.request_shutdown('done')


class Echo(LiloNode):
    """Replies to each /data message and counts its sim-time timer firings."""

    NAME = 'echo'
    PARAMETERS = (ParamSpec('rate_hz', float, 'timer', minimum=0.1, maximum=100.0),)

    def __init__(self, host):
        super().__init__(host)
        self.pub = host.create_publisher('/reply', STRING, STREAM)
        self.latched_seen = []
        self.timer_times = []
        host.create_subscription('/data', STRING, lambda m: self.pub.publish(make(STRING, data='re ' + m.data)), STREAM)
        host.create_subscription('/latched', STRING, lambda m: self.latched_seen.append(m.data), LATCHED)
        host.create_timer(1.0 / self.params.rate_hz, lambda: self.timer_times.append(host.now_us()))


def build(tmp_path, echo_rate=10.0):
    graph = LockstepGraph()
    src = graph.add_node(Source, param_file=write_params(tmp_path, 'source', {'period_s': 0.01}))
    echo = graph.add_node(Echo, param_file=write_params(tmp_path, 'echo', {'use_sim_time': True, 'rate_hz': echo_rate}))
    return graph, src, echo


def test_messages_arrive_before_the_next_tick_and_timers_follow_sim_time(tmp_path):
    graph, src, echo = build(tmp_path)
    assert graph.spin() == 'done'
    # Every reply arrived within the tick that produced its frame.
    assert src.got == [(t, f're frame {t}') for t in range(100_000, 600_000, 100_000)]
    # The 10 Hz sim-time timer fired once per 0.1 s of /clock, not per steady tick.
    assert echo.timer_times == [100_000, 200_000, 300_000, 400_000, 500_000]
    assert graph.steady_ns == 50_000_000
    # A latched message published before the subscriber existed still reached it.
    assert echo.latched_seen == ['map']


def test_two_runs_are_identical(tmp_path):
    runs = []
    for _ in range(2):
        graph, src, echo = build(tmp_path, echo_rate=20.0)
        graph.spin()
        runs.append((src.got, echo.timer_times))
    assert runs[0] == runs[1] and len(runs[0][1]) == 5  # 20 Hz on a clock stepping 0.1 s fires once per step


def test_qos_mismatch_and_wrong_type_are_refused(tmp_path):
    graph, src, echo = build(tmp_path)

    class Strict(LiloNode):
        NAME = 'strict'

        def __init__(self, host):
            super().__init__(host)
            host.create_subscription('/clock', codecs.CLOCK, lambda m: None, QoS(depth=1, reliable=True))

    with pytest.raises(NodeDied, match='node strict died: topic /clock: publisher QoS'):
        graph.add_node(Strict, param_file=write_params(tmp_path, 'strict', {'use_sim_time': True}))
    with pytest.raises(ConfigError, match='has type'):
        graph.publish('/data', codecs.CLOCK, codecs.clock_msg(1), STREAM)


def test_a_failing_callback_names_its_node(tmp_path):
    graph, src, echo = build(tmp_path)
    echo.pub = None  # the next /data message makes Echo's callback raise
    with pytest.raises(NodeDied, match='node echo died'):
        graph.spin()


def test_parameters_are_typed_bounded_and_required(tmp_path):
    specs = (
        ParamSpec('rate_hz', float, 'r', minimum=1.0, maximum=20.0),
        ParamSpec('name', str, 'n', choices=('a', 'b')),
        ParamSpec('count', int, 'c', minimum=0),
        ParamSpec('flag', bool, 'f'),
    )
    ok = resolve_parameters(
        specs, {'rate_hz': 10.0, 'name': 'a', 'count': 3, 'flag': False, 'use_sim_time': True}, 'n1'
    )
    assert ok.rate_hz == 10.0 and ok.count == 3 and ok.name == 'a' and ok.flag is False
    with pytest.raises(AttributeError):
        ok.rate_hz = 3.0
    cases = [
        ({'rate_hz': 30.0}, "'rate_hz' = 30.0 is above"),
        ({'rate_hz': 0.5}, 'below'),
        ({'name': 'c'}, "'name' must be one of a, b, got 'c'"),
        ({'count': 1.5}, "'count' must be an integer"),
        ({'flag': 1}, "'flag' must be true or false"),
        ({'rate_hz': 10}, r'must be a floating-point number \(write 10.0\)'),
        ({'rate_hz': 'fast'}, "'rate_hz' must be a number"),
        ({'rate_hz': float('nan')}, "'rate_hz' must be finite"),
        ({'extra': 1}, r"unknown parameter\(s\) \['extra'\]"),
    ]
    base = {'rate_hz': 10.0, 'name': 'a', 'count': 0, 'flag': True}
    for change, message in cases:
        with pytest.raises(ConfigError, match=message):
            resolve_parameters(specs, {**base, **change}, 'n1')
    with pytest.raises(ConfigError, match=r"\['count'\] missing"):
        resolve_parameters(specs, {k: v for k, v in base.items() if k != 'count'}, 'n1')

    path = tmp_path / 'p.yaml'
    path.write_text(
        yaml.safe_dump({'/**': {'ros__parameters': {'flag': True}}, 'n1': {'ros__parameters': {'count': 2}}})
    )
    assert load_param_file(path, 'n1') == {'flag': True, 'count': 2}
    with pytest.raises(ConfigError, match='no ros__parameters for node'):
        path.write_text(yaml.safe_dump({'other': {'ros__parameters': {'a': 1}}}))
        load_param_file(path, 'n1')
    with pytest.raises(ConfigError, match='cannot read parameter file'):
        load_param_file(tmp_path / 'missing.yaml', 'n1')


def test_latched_samples_are_kept_per_publisher_and_acks_follow_delivery(tmp_path):
    class Announcer(LiloNode):
        """Two of these latch on one topic, as every node does on /lilo/graph/ready."""

        PARAMETERS = ()

        def __init__(self, host):
            super().__init__(host)
            self.pub = host.create_publisher('/ready', STRING, LATCHED)
            self.pub.publish(make(STRING, data=f'{self.NAME} old'))
            self.pub.publish(make(STRING, data=f'{self.NAME} up'))

    first = type('First', (Announcer,), {'NAME': 'first'})
    second = type('Second', (Announcer,), {'NAME': 'second'})
    graph = LockstepGraph()
    a = graph.add_node(first, {})
    graph.add_node(second, {})

    acked_in_callback = []

    class Late(LiloNode):
        NAME = 'late'
        DEPTH = 10

        def __init__(self, host):
            super().__init__(host)
            self.seen = []
            host.create_subscription('/ready', STRING, self.on, QoS(depth=self.DEPTH, transient_local=True))

        def on(self, msg):
            self.seen.append(msg.data)
            # while this callback runs, nothing of a's is still queued once its sample was delivered
            acked_in_callback.append(a.pub.wait_for_all_acked(0.0))

    late = graph.add_node(Late, {})
    # DDS keeps the last sample of each writer (depth 1), not the last sample of the topic
    assert late.seen == ['first up', 'second up'] and a.pub.subscription_count() == 1
    # ... but a late reader's history holds only its depth of them, across the writers of the keyless topic
    shallow = graph.add_node(type('Shallow', (Late,), {'NAME': 'shallow', 'DEPTH': 1}), {})
    assert shallow.seen == ['second up']
    assert acked_in_callback == [True, True, True]
    a.pub.publish(make(STRING, data='queued'))  # queued until the graph next settles: not acknowledged yet
    assert not a.pub.wait_for_all_acked(0.0) and late.seen[-1] == 'second up'
    graph.publish('/other', STRING, make(STRING, data='x'), STREAM)
    assert late.seen[-1] == 'queued' and a.pub.wait_for_all_acked(0.0)
    graph2 = LockstepGraph()
    echo = graph2.add_node(Echo, param_file=write_params(tmp_path, 'echo', {'use_sim_time': True, 'rate_hz': 10.0}))
    graph2.add_node(Source, param_file=write_params(tmp_path, 'source', {'period_s': 0.01}))
    # the sim-time node counts as a /clock subscriber, as rclpy's TimeSource subscribes it
    assert graph2.endpoints('echo')['subscribes'] == {'/data', '/latched'} and echo.pub.subscription_count() == 1
    assert graph2.nodes['source'].clock.subscription_count() == 1


class Ticker(LiloNode):
    """A sim-time node recording its 1 s timer's firings and the /data messages it received, in order."""

    NAME = 'ticker'

    def __init__(self, host):
        super().__init__(host)
        self.events = []
        host.create_subscription('/data', STRING, lambda m: self.events.append(m.data), STREAM)
        host.create_timer(1.0, lambda: self.events.append(f'timer {host.now_us() // 1_000_000}'))


def clock(graph, seconds, *then):
    """Publish /clock at ``seconds`` and the /data messages ``then`` in one burst, as sim_bridge does a tick."""
    items = [('/clock', codecs.CLOCK, codecs.clock_msg(int(seconds * 1e6)), QoS(depth=1, reliable=False))]
    items += [('/data', STRING, make(STRING, data=text), STREAM) for text in then]
    graph.publish_burst(items)


def test_a_timer_made_ready_by_clock_fires_before_the_messages_published_after_it():
    # rclpy's executor takes the wait cycle's ready timers before its ready subscriptions
    graph = LockstepGraph()
    node = graph.add_node(Ticker, {'use_sim_time': True})
    clock(graph, 1, 'frame 1')
    clock(graph, 1.5, 'frame 1.5')
    clock(graph, 2, 'frame 2')
    assert node.events == ['timer 1', 'frame 1', 'frame 1.5', 'timer 2', 'frame 2']


def test_a_backward_clock_jump_restarts_a_timer_one_period_later_as_rcl_does():
    graph = LockstepGraph()
    node = graph.add_node(Ticker, {'use_sim_time': True})
    for t in (10, 11, 12):
        clock(graph, t)
    clock(graph, 12.7)
    clock(graph, 12.3)  # back, but not past the last call (12): the timer keeps its due time, 13
    clock(graph, 13)
    clock(graph, 5)  # back past the last call: no firing at the jump, the next one period later
    clock(graph, 5.9)
    clock(graph, 6)
    clock(graph, 8.5)  # forward past a due time: fires once and moves on by whole periods
    clock(graph, 9)
    clock(graph, 9.5)
    assert node.events == ['timer 10', 'timer 11', 'timer 12', 'timer 13', 'timer 6', 'timer 8', 'timer 9']
