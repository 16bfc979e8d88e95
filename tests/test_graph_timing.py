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
