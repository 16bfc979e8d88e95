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
