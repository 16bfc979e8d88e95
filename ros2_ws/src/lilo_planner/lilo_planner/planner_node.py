"""planner node: PDM-Closed at a fixed rate on sim time, driven by the behavior-command topic.

A thin adapter around :class:`lilo_planner.pdm.planner.PDMClosedPlanner`: the route and map reference
(latched) initialise it for each scenario, the frame stream fills the planner's 2 s buffer
(:class:`FrameAssembler`), and each timer tick plans from the tick's own frame: the newest frame, once it is
stamped at the node's clock or later. Under rclpy the executor runs a ready timer before the ready
subscriptions of its wait cycle, so the tick's timer may fire before or after the tick's frame arrives; a
frame older than the clock is one sim_bridge no longer waits for, so the tick waits for its own frame
instead (and plans it as soon as it is complete). A new route makes the planner due: iteration 0 is
planned whatever the timer did at the scenario's first /clock — it may have fired before the route
arrived, or, when /clock jumped back to an earlier log, not at all (rcl restarts a timer one period after
a backward jump, and sim_bridge publishes that /clock once and waits for the trajectory) — and whatever the
clock reads: after a jump it may still read the previous scenario's time (its /clock is best effort and
travels apart from the frame), so the staleness test does not apply to iteration 0. The
trajectory is stamped with the ego state it was planned from, which is how sim_bridge matches it to its tick.

Behavior: the ``behavior`` parameter (a preset name or a parameters file) until a valid command arrives on
the behavior-command topic; a command whose parameters do not hash to its ``hash`` is refused and logged.
A command decided on a frame not planned yet drives that frame and the frames after it, as in the direct run,
and with ``decision_period_s`` (the lockstep host, lockstep over DDS) each decision frame waits for its
decision (:class:`lilo_planner.command_timing.CommandTiming`). The behavior in use is republished (latched) on the
active-behavior topic, stamped with the scenario time it took effect (the route's first iteration, the first
frame planned with a held command, or a command's arrival on the sim clock).

Readiness: once the route and the map reference of a scenario are in, the node initialises its planner for
it and acknowledges the scenario on ``/lilo/graph/ready``; before the first acknowledgement it plans once
with a throwaway planner (:func:`lilo_planner.warmup.warm_up`), so the compiled kernels are warm when
sim_bridge sends the first iteration.
"""

from __future__ import annotations

from lilo_common.maps.map_api import get_map_api
from lilo_common.messages import codecs
from lilo_common.planning import PlannerInitialization
from lilo_common.runtime import topics
from lilo_common.runtime.frames import FrameAssembler
from lilo_common.runtime.host import LiloNode
from lilo_common.runtime.parameters import ParamSpec
from lilo_common.runtime.readiness import Readiness
from lilo_planner.behavior import resolve_behavior
from lilo_planner.behavior_command import behavior_to_command, command_to_behavior
from lilo_planner.command_timing import CommandTiming
from lilo_planner.pdm.planner import PDMClosedPlanner, PDMOptions
from lilo_planner.variants import VARIANTS
from lilo_planner.warmup import warm_up


class PlannerNode(LiloNode):
    NAME = 'planner_node'
    PACKAGE = 'lilo_planner'
    PARAMETERS = (
        ParamSpec(
            'variant',
            str,
            'pdm_closed (fixed quirks), pdm_closed_faithful (upstream quirks) or pdm_closed_lookahead '
            '(fixed quirks, objects observed out to the braking distance)',
            choices=VARIANTS,
        ),
        ParamSpec('rate_hz', float, 'planning rate on sim time', minimum=0.5, maximum=50.0),
        ParamSpec('behavior', str, 'behavior until a command arrives: a preset name or a YAML/JSON file'),
        ParamSpec('publish_proposals', bool, 'publish a MarkerArray of the scored proposals'),
        ParamSpec(
            'decision_period_s',
            float,
            "the reasoner's period_s: each decision frame waits for its decision (lockstep); 0: never waits",
            minimum=0.0,
            maximum=600.0,
        ),
    )

    def __init__(self, host):
        super().__init__(host)
        self.behavior = resolve_behavior(self.params.behavior or None)
        self.behavior_source = 'default'
        self.frames = FrameAssembler()
        self.map_ref: tuple[str, str] | None = None
        self.map_token = ''
        self.acknowledged = ''
        self.warm = False
        self.planner: PDMClosedPlanner | None = None
        self.planned_us: int | None = None
        self.timing = CommandTiming(self.params.decision_period_s)
        self.due = False
        pub = host.create_publisher
        self.trajectory_pub = pub(topics.TRAJECTORY.name, topics.TRAJECTORY.msgtype, topics.TRAJECTORY.qos)
        self.proposals_pub = pub(topics.PROPOSALS.name, topics.PROPOSALS.msgtype, topics.PROPOSALS.qos)
        self.active_pub = pub(topics.ACTIVE_BEHAVIOR.name, topics.ACTIVE_BEHAVIOR.msgtype, topics.ACTIVE_BEHAVIOR.qos)
        self.subscribe(topics.ROUTE, self.on_route)
        self.subscribe(topics.MAP, self.on_map)
        self.subscribe(topics.BEHAVIOR_COMMAND, self.on_behavior)
        for topic, add in (
            (topics.EGO_STATE, self.frames.add_ego),
            (topics.TRACKED_OBJECTS, self.frames.add_objects),
            (topics.TRAFFIC_LIGHTS, self.frames.add_lights),
        ):
            self.subscribe(topic, lambda msg, add=add: add(msg) and self.try_plan())
        self.timer(1.0 / self.params.rate_hz, self.on_timer)
        self.readiness = Readiness(host)
        self.readiness.up()

    # --- inputs -----------------------------------------------------------------------------------

    def on_route(self, msg) -> None:
        self.frames.reset(codecs.msg_to_route(msg))
        self.planner = None
        self.planned_us = None
        self.timing.reset(self.frames.route.time_us)
        self.due = True  # iteration 0, whatever the timer's phase after the scenario's /clock (module doc)
        self.publish_active(self.frames.route.time_us)
        self.acknowledge()

    def on_map(self, msg) -> None:
        self.map_ref = (msg.map_root, msg.map_name)
        self.map_token = msg.scenario_token
        self.planner = None
        self.acknowledge()

    def acknowledge(self) -> None:
        """Initialise for the scenario once its route and map are in (warming the kernels the first time)."""
        route = self.frames.route
        if route is None or self.map_ref is None or route.scenario_token != self.map_token:
            return
        if self.acknowledged == route.scenario_token:
            return
        warmup_s, detail = 0.0, ''
        if not self.warm:
            options = PDMOptions.for_variant(self.params.variant)
            warmup_s = warm_up(self.behavior, options, get_map_api(*self.map_ref), route.roadblock_ids)
            self.warm, detail = True, 'PDM-Closed kernels compiled'
        self._ensure_planner()
        self.acknowledged = route.scenario_token
        self.readiness.scenario(route.scenario_token, warmup_s, detail)

    def on_behavior(self, msg) -> None:
        """A command that does not decode or hash-check is refused by the error policy (the behavior stays)."""
        data = codecs.msg_to_behavior_command(msg)
        behavior = command_to_behavior(data)
        self.log.info(
            'behavior %s from %s%s', behavior.identity, data.source, f': {data.rationale}' if data.rationale else ''
        )
        now = self.timing.command(data.time_us, (behavior, data.source or 'operator'))
        if now is not None:
            self.use_behavior(*now, self.host.now_us())
        self.try_plan()  # the frame that waited for this decision

    def use_behavior(self, behavior, source: str, time_us: int) -> None:
        self.behavior, self.behavior_source = behavior, source
        if self.planner is not None:
            self.planner.set_behavior(behavior)
        self.publish_active(time_us)

    def publish_active(self, time_us: int) -> None:
        self.active_pub.publish(
            codecs.behavior_command_to_msg(behavior_to_command(self.behavior, self.behavior_source, time_us=time_us))
        )

    # --- planning ---------------------------------------------------------------------------------

    def on_timer(self) -> None:
        self.due = True
        self.try_plan()

    def try_plan(self) -> None:
        """Plan the tick's own frame once the tick is due and that frame is complete (see the module doc)."""
        latest = self.frames.latest
        if not self.due or latest is None or latest.time_us == self.planned_us or self.frames.iteration < 0:
            return
        iteration = self.frames.iteration
        if latest.time_us < self.host.now_us() and iteration > 0:
            return  # the previous tick's frame: sim_bridge has moved on, this tick's frame is still coming
        if self.timing.blocked(latest.time_us, iteration):
            return  # the decision on this frame is not in yet (lockstep); its command plans it
        if self.timing.missed is not None:
            self.log.error(
                'no decision for frame %d before sim_bridge went on; not waiting for decisions in this scenario',
                self.timing.missed,
            )
            self.timing.missed = None
        held = self.timing.due_command(latest.time_us)
        if held is not None:
            self.use_behavior(*held, latest.time_us)
        planner_input = self.frames.planner_input()
        planner = self._ensure_planner()
        if planner is None:
            return
        trajectory = planner.compute_trajectory(planner_input)
        self.due = False
        self.planned_us = latest.time_us
        self.timing.planned_frame(latest.time_us, iteration)
        self.trajectory_pub.publish(
            codecs.trajectory_to_msg(
                trajectory, latest.time_us, planner.name, self.behavior.name, self.behavior.value_hash
            )
        )
        record = planner.last
        if self.params.publish_proposals and record.proposal_xy is not None:
            self.proposals_pub.publish(
                codecs.proposals_to_markers(record.proposal_xy, record.scores, latest.time_us, record.best)
            )

    def _ensure_planner(self) -> PDMClosedPlanner | None:
        if self.planner is None:
            route = self.frames.route
            if route is None or self.map_ref is None:
                self.log.warning('no route or map reference yet; not planning')
                return None
            self.planner = PDMClosedPlanner(self.behavior, PDMOptions.for_variant(self.params.variant))
            self.planner.initialize(
                PlannerInitialization(route.roadblock_ids, route.mission_goal, get_map_api(*self.map_ref))
            )
        return self.planner


def main(args=None) -> int:
    from lilo_common.runtime.rclpy_host import main_for

    return main_for(PlannerNode, args)


if __name__ == '__main__':  # python -m lilo_planner.planner_node --ros-args --params-file FILE
    raise SystemExit(main())
