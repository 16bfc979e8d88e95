"""The nodes under the delivery order of a real rclpy executor: a sim-time timer made ready by a /clock runs
before the tick's frames are delivered (rclpy's executor takes a wait cycle's ready timers before its ready
subscriptions), and each tick must still be planned from its own frame."""

from dataclasses import replace

from lilo_bringup.regression_bags import BAGS_DIR, SCENARIO_TYPES, bag_name
from lilo_common.messages import codecs
from lilo_common.runtime import topics
from lilo_common.runtime.lockstep import LockstepGraph
from lilo_common.runtime.replay import read_bag

FRAME_TOPICS = (
    topics.ROUTE,
    topics.MAP,
    topics.EGO_STATE,
    topics.TRACKED_OBJECTS,
    topics.TRAFFIC_LIGHTS,
)


def frame_stream(small_dataset):
    """A regression bag's /clock and frame-stream messages in recorded order, the map pointed at this session's
    generated copy."""
    wanted = {t.name: t for t in (topics.CLOCK, *FRAME_TOPICS)}
    maps_root = str(small_dataset / 'maps')
    for item in read_bag(BAGS_DIR / bag_name(SCENARIO_TYPES[0])):
        if item.topic in wanted:
            msg = replace(item.msg, map_root=maps_root) if item.topic == topics.MAP.name else item.msg
            yield wanted[item.topic], msg


def test_the_planner_plans_every_tick_from_its_own_frame_when_its_timer_comes_first(small_dataset):
    from lilo_planner.planner_node import PlannerNode

    graph = LockstepGraph()
    graph.add_node(PlannerNode)
    planned = []  # (the planner's clock when it published, the stamp of the frame it planned)
    graph.tap(
        lambda topic, _type, msg, _steady, _qos: (
            topic == topics.TRAJECTORY.name and planned.append((graph.ros_time_ns // 1000, codecs.stamp_us(msg)))
        )
    )
    burst, ticks, start_us = [], [], None
    for topic, msg in frame_stream(small_dataset):
        if topic is topics.CLOCK:
            # Each /clock alone first: the timer it makes ready runs before the tick's frames arrive.
            graph.publish_burst(burst)
            graph.publish(topic.name, topic.msgtype, msg, topic.qos)
            burst = []
            continue
        if topic is topics.ROUTE:
            start_us = codecs.stamp_us(msg)
        if topic is topics.EGO_STATE and codecs.stamp_us(msg) >= start_us:
            ticks.append(codecs.stamp_us(msg))
        burst.append((topic.name, topic.msgtype, msg, topic.qos))
    graph.publish_burst(burst)
    graph.close()
    # Iteration 0 too (its timer fired at the scenario's /clock, before the route), and never a stale frame.
    assert len(ticks) >= 140 and planned == [(t, t) for t in ticks]


#: Three val14 types whose scenarios start /clock back in time, then forward (the premise is asserted).
JUMP_TYPES = ('behind_long_vehicle', 'changing_lane', 'high_lateral_acceleration')


def test_scenarios_after_backward_and_forward_clock_jumps_drive_as_the_direct_run(small_dataset, tmp_path):
    # rcl restarts a timer one period after a backward /clock jump, so at a scenario that starts earlier in sim
    # time than the last one ended the planner's timer does not fire at iteration 0; sim_bridge publishes
    # that /clock once and waits for a trajectory.
    from lilo_bringup.graph_runner import build_graph, run_graph
    from lilo_common.dataset import load_split, maps_root
    from lilo_common.nuplan_db.scenario_builder import load_scenario
    from lilo_sim_bridge.evaluation.results import load_finished
    from lilo_sim_bridge.evaluation.runner import evaluate

    refs = load_split(small_dataset, 'val14', types=list(JUMP_TYPES))
    starts = [load_scenario(r, maps_root(small_dataset)).time_us_at(0) for r in refs]
    assert len(refs) == 3 and starts[1] < starts[0] < starts[2]
    graph = build_graph(small_dataset, 'val14', types=list(JUMP_TYPES), nodes=('planner',), output_dir=tmp_path / 'g')
    results = run_graph(graph)
    assert [(r.scenario_token, r.fallback_ticks) for r in results] == [(r.token, 0) for r in refs]
    evaluate('pdm_closed', refs, maps_root(small_dataset), workers=1, out=tmp_path / 'direct', progress=False)
    direct, nodes = load_finished(tmp_path / 'direct', 'pdm_closed'), load_finished(tmp_path / 'g', 'pdm_closed')
    for ref in refs:
        assert nodes[ref.token]['score'] == direct[ref.token]['score']
        assert nodes[ref.token]['ego_path'] == direct[ref.token]['ego_path']


def test_the_six_node_graph_decides_and_plans_iteration_0_after_every_clock_jump(small_dataset, tmp_path):
    # The whole LiloDriver graph over the same jumps: every node acknowledges each scenario, the reasoner
    # decides on each scenario's first frame and the planner plans it, so no tick brakes.
    from lilo_bringup.graph_runner import run_graph
    from lilo_bringup.regression_bags import bag_graph, seeded_checkpoint, serving_copy

    checkpoint = seeded_checkpoint(tmp_path / 'seeded.pt')
    graph = bag_graph(
        small_dataset, serving_copy(tmp_path / 'memory.db'), checkpoint, types=list(JUMP_TYPES), max_iterations=5
    )
    decisions, starts = [], []
    graph.tap(
        lambda topic, _type, msg, _s, _q: (
            decisions.append((msg.scenario_token, codecs.stamp_us(msg)))
            if topic == topics.REASONER_DECISION.name
            else starts.append((msg.scenario_token, codecs.stamp_us(msg)))
            if topic == topics.ROUTE.name
            else None
        )
    )
    results = run_graph(graph)
    assert [r.fallback_ticks for r in results] == [0, 0, 0]
    assert decisions == starts and len(starts) == 3


def ticks_planned(graph) -> list[tuple[int, str]]:
    """(stamp, behavior name) of every trajectory the graph's planner publishes, as it publishes them."""
    planned = []
    graph.tap(
        lambda topic, _type, msg, _s, _q: (
            topic == topics.TRAJECTORY.name and planned.append((codecs.stamp_us(msg), msg.behavior_name))
        )
    )
    return planned


def ticks(small_dataset, count: int):
    """The bag's frame stream cut into its first ``count`` ticks: (the tick's /clock, the rest of its burst),
    tick 0 holding the route, map and history."""
    out = []
    for topic, msg in frame_stream(small_dataset):
        if topic is topics.CLOCK:
            if len(out) == count:
                break
            out.append([(topic, msg), []])
        else:
            out[-1][1].append((topic, msg))
    return out


def send(graph, items) -> None:
    graph.publish_burst([(topic.name, topic.msgtype, msg, topic.qos) for topic, msg in items])


def command(preset: str, stamp_us: int):
    from lilo_planner.behavior import get_preset
    from lilo_planner.behavior_command import behavior_to_command

    data = behavior_to_command(get_preset(preset), 'reasoner', time_us=stamp_us)
    return topics.BEHAVIOR_COMMAND, codecs.behavior_command_to_msg(data)


def test_the_planner_plans_iteration_0_when_its_clock_still_reads_the_previous_scenario(small_dataset):
    # After a /clock jump the scenario's first /clock (best effort, apart from the frames) may reach the
    # planner after iteration 0's frame; until then its clock reads the previous scenario's time, and that
    # frame is no stale one. When that /clock comes it jumps back, so no timer fires for iteration 0 after.
    from lilo_planner.planner_node import PlannerNode

    graph = LockstepGraph()
    graph.add_node(PlannerNode)
    planned = ticks_planned(graph)
    stream = ticks(small_dataset, 5)
    (clock0, rest0), *later = stream
    previous = replace(clock0[1], clock=codecs.time_msg(codecs.time_us_of(clock0[1].clock) + 86_400 * 10**6))
    send(graph, [(topics.CLOCK, previous)])  # the previous scenario's last tick, a day later in sim time
    send(graph, rest0)
    send(graph, [clock0])
    for clock, rest in later:
        send(graph, [clock, *rest])
    graph.close()
    assert [t for t, _ in planned] == [codecs.time_us_of(clock.clock) for (_, clock), _ in stream]


def test_a_decision_that_comes_before_its_frame_is_planned_drives_that_frame(small_dataset):
    # Under DDS the command may be taken before its frame (the planner's subscriptions run in creation order, the
    # command's before the frame's): frame k is planned with it, as in the direct run, and frame k - 1 without.
    from lilo_planner.planner_node import PlannerNode

    graph = LockstepGraph()
    graph.add_node(PlannerNode)
    planned = ticks_planned(graph)
    stream = ticks(small_dataset, 5)
    for k, (clock, rest) in enumerate(stream):
        early = [command('assertive', codecs.time_us_of(clock[1].clock))] if k == 2 else []
        send(graph, [clock, *early, *rest])
    graph.close()
    assert [b for _, b in planned] == ['default'] * 2 + ['assertive'] * 3


def test_in_lockstep_a_decision_frame_waits_for_its_decision(small_dataset, caplog):
    # decision_period_s (the lockstep host, bringup --lockstep): iteration 0 is planned only with the decision on
    # it, however late it comes; a decision that never comes costs one frame (sim_bridge's timeout), then the wait
    # ends.
    import logging

    from lilo_bringup.nodes import lockstep_parameters
    from lilo_planner.planner_node import PlannerNode

    lockstep = lockstep_parameters()['planner_node']
    assert lockstep['decision_period_s'] == 15.0
    graph = LockstepGraph()
    graph.add_node(PlannerNode, lockstep)
    planned = ticks_planned(graph)
    stream = ticks(small_dataset, 4)
    (clock0, rest0), *later = stream
    t = [codecs.time_us_of(clock.clock) for (_, clock), _ in stream]
    send(graph, [clock0, *rest0])
    assert planned == []  # iteration 0 waits
    send(graph, [command('assertive', t[0])])
    assert planned == [(t[0], 'assertive')]
    for clock, rest in later:
        send(graph, [clock, *rest])
    graph.close()
    assert planned == [(s, 'assertive') for s in t]

    graph = LockstepGraph()
    graph.add_node(PlannerNode, lockstep)
    planned = ticks_planned(graph)
    with caplog.at_level(logging.ERROR, logger='lilo.planner_node'):
        for clock, rest in ticks(small_dataset, 4):
            send(graph, [clock, *rest])
    graph.close()
    assert [s for s, _ in planned] == t[1:]
    assert f'no decision for frame {t[0]} before sim_bridge went on' in caplog.text


def test_a_decision_is_read_with_the_retrieval_of_its_own_frame():
    # Under DDS the memory's retrieval of the next frame may reach the recorder before the decision on this one.
    from lilo_bringup.graph_runner import DecisionTap

    messages = read_bag(BAGS_DIR / bag_name(SCENARIO_TYPES[0]))
    (decision,) = [m for m in messages if m.topic == topics.REASONER_DECISION.name]
    stamp = codecs.stamp_us(decision.msg)
    (own,) = [m for m in messages if m.topic == topics.MEMORY_RETRIEVAL.name and codecs.stamp_us(m.msg) == stamp]
    later = replace(
        own.msg,
        header=replace(own.msg.header, stamp=codecs.time_msg(stamp + 100_000)),
        cluster_id=own.msg.cluster_id + 1,
    )
    taps = []
    for order in ((own.msg, decision.msg), (own.msg, later, decision.msg)):
        tap = DecisionTap()
        for msg in order:
            tap(
                topics.REASONER_DECISION.name if msg is decision.msg else topics.MEMORY_RETRIEVAL.name, '', msg, 0, None
            )
        taps.append(tap.records)
    assert taps[0] == taps[1] and taps[0][0].cluster_id == own.msg.cluster_id
