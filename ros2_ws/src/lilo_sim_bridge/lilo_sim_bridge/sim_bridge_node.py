"""sim_bridge node: the closed-loop simulator as the graph's clock source.

A thin adapter around :class:`lilo_sim_bridge.simulation.ClosedLoop` (the loop ``run_simulation`` uses):

- before a scenario starts, every node named in ``wait_for_nodes`` must be up (``lilo_msgs/NodeReady``),
  each frame-stream topic (clock, ego state, objects, lights, route, map) must have ``min_subscriptions``
  matched subscriptions (``get_subscription_count`` on ROS) and, with ``wait_for_recorder``, every published
  topic one more (the bag recorder's), so nothing published at the start is lost;
- a scenario starts by publishing ``/clock`` at its first iteration's time (so ``use_sim_time`` nodes and a
  recorder have a time before anything else arrives), the map reference and the route (latched), and the
  logged history frames (ego state, tracked objects, traffic lights; they fill the planner's 2 s buffer);
  iteration 0 follows once each node in ``wait_for_nodes`` has acknowledged the scenario (the planner
  acknowledges after initialising for the route and, the first time, warming its compiled kernels: the
  first ticks never brake because a cold numba cache made the planner slow);
- each published iteration is ``/clock`` + ego state (lilo_msgs/EgoState and nav_msgs/Odometry) + tracked
  objects + traffic lights, all stamped with the iteration's log time;
- a steady-time poll waits for the planner's trajectory stamped with that time. When it comes and is valid,
  the loop steps with it; when none comes within ``trajectory_timeout_s`` or it is invalid, the loop brakes
  (holds the pose at zero speed through the same controller) and the reason is logged. In lockstep
  (``bringup.sh --lockstep``: :func:`lilo_bringup.nodes.lockstep_parameters`) that timeout is long, and the
  planner does not plan a decision frame before it holds its decision, so the simulation
  waits for the model at each decision point as on the lockstep host;
- at the end the scenario's metrics (:func:`lilo_sim_bridge.metrics.compute_metrics`) are published on the
  scenario-result topic and, with ``output_dir``, written to ``<output_dir>/scenarios/<planner>/<token>.json``
  (the evaluation's record schema and writer, :mod:`lilo_sim_bridge.evaluation.results`);
- the Trigger service starts the next scenario (or ``auto_advance`` does); after the last one, when
  ``shutdown_when_done``, the node waits until every subscriber acknowledged the last scenario result
  (``wait_for_all_acked``, at most ``result_ack_timeout_s``) and then requests shutdown;
- a graph that is not ready within ``ready_timeout_s``, or results nobody acknowledged within
  ``result_ack_timeout_s``, end the run as a failure (the process exits non-zero, so bringup reports it);
- the scenario result is stamped with the last /clock of its scenario (the last iteration published).
"""

from __future__ import annotations

from pathlib import Path

from lilo_common.dataset import load_split, maps_root
from lilo_common.errors import ConfigError, DataError, LiloError
from lilo_common.messages import codecs
from lilo_common.messages.typestore import make
from lilo_common.nuplan_db.scenario_builder import load_scenario
from lilo_common.runtime import topics
from lilo_common.runtime.host import LiloNode
from lilo_common.runtime.parameters import ParamSpec
from lilo_common.runtime.readiness import ReadinessTracker
from lilo_sim_bridge.evaluation.results import failed_record, identity, ok_record, to_percent, write_result
from lilo_sim_bridge.metrics import compute_metrics
from lilo_sim_bridge.simulation import ClosedLoop

#: What every node driving or perceiving the loop subscribes to.
FRAME_TOPICS = tuple(
    t.name
    for t in (topics.CLOCK, topics.EGO_STATE, topics.TRACKED_OBJECTS, topics.TRAFFIC_LIGHTS, topics.ROUTE, topics.MAP)
)


def _csv(text: str) -> list[str] | None:
    items = [t.strip() for t in text.split(',') if t.strip()]
    return items or None


class SimBridgeNode(LiloNode):
    NAME = 'sim_bridge_node'
    PACKAGE = 'lilo_sim_bridge'
    PARAMETERS = (
        ParamSpec('data_dir', str, 'dataset folder (DIR/maps, DIR/splits/<split>/*.db)'),
        ParamSpec('split', str, 'split name, e.g. val14 (or the folder of its .db logs)'),
        ParamSpec('maps_root', str, 'nuPlan maps root; empty: <data_dir>/maps'),
        ParamSpec('per_type', int, 'at most this many scenarios per type; 0: all', minimum=0),
        ParamSpec('scenario_types', str, 'comma-separated scenario types; empty: all'),
        ParamSpec('scenario_tokens', str, 'comma-separated anchor tokens; empty: all'),
        ParamSpec('max_iterations', int, 'stop each scenario after this many ticks; 0: the whole scenario', minimum=0),
        ParamSpec('poll_period_s', float, 'steady-time period of the trajectory poll', minimum=0.001, maximum=1.0),
        ParamSpec(
            'trajectory_timeout_s',
            float,
            'brake when no trajectory came within this time (lockstep: long, the simulation waits for the graph)',
            minimum=0.001,
            maximum=3600.0,
        ),
        ParamSpec('wait_for_nodes', str, 'comma-separated nodes that must be up and acknowledge each scenario'),
        ParamSpec('min_subscriptions', int, 'matched subscriptions each frame-stream topic needs first', minimum=0),
        ParamSpec('wait_for_recorder', bool, 'every published topic needs one more subscription (a bag recorder)'),
        ParamSpec(
            'ready_timeout_s',
            float,
            'give up when the graph is not ready within this time',
            minimum=0.1,
            maximum=3600.0,
        ),
        ParamSpec(
            'result_ack_timeout_s',
            float,
            'wait at most this long for the last result to be acknowledged',
            minimum=0.0,
            maximum=600.0,
        ),
        ParamSpec('auto_advance', bool, 'start the next scenario when one ends (else wait for the service)'),
        ParamSpec('shutdown_when_done', bool, 'request shutdown after the last scenario'),
        ParamSpec('output_dir', str, 'write <output_dir>/scenarios/<planner>/<token>.json; empty: do not write'),
    )

    def __init__(self, host):
        super().__init__(host)
        p = self.params
        if not p.split or not (p.data_dir or p.maps_root):
            raise ConfigError(f'{self.NAME}: set the data_dir (or maps_root) and split parameters')
        if p.max_iterations == 1:
            raise ConfigError(
                f'{self.NAME}: parameter max_iterations must be 0 (whole scenarios) or at least 2 '
                f'(the metrics need two samples), got 1'
            )
        self.maps_root = maps_root(p.data_dir, p.maps_root or None)
        self.refs = load_split(p.data_dir, p.split, _csv(p.scenario_types), p.per_type or None, _csv(p.scenario_tokens))
        if not self.refs:
            raise DataError(f'{self.NAME}: no scenarios in split {p.split!r} of {p.data_dir} match the filter')
        self.next_index = 0
        self.loop: ClosedLoop | None = None
        self.trajectory = None
        self.trajectory_meta = ('', '', '')
        self.published_at = 0.0
        self.wait_for_nodes = _csv(p.wait_for_nodes) or []
        self.readiness = ReadinessTracker(host)
        self.waiting_since = host.steady_s()
        self.awaiting_ack = False
        self.last_wait_log = -1e9
        self.closing: tuple[str, float] | None = None
        self.last_clock_us: int | None = None
        self.waiting_for_trigger = not p.auto_advance
        self.results: list[codecs.ScenarioResultData] = []
        self.last_history = None  # the SimulationHistory of the last finished scenario (lilo eval --graph)
        pub = host.create_publisher
        self.pubs = {
            t.name: pub(t.name, t.msgtype, t.qos)
            for t in (
                topics.CLOCK,
                topics.EGO_STATE,
                topics.EGO_ODOMETRY,
                topics.TRACKED_OBJECTS,
                topics.TRAFFIC_LIGHTS,
                topics.ROUTE,
                topics.MAP,
                topics.SCENARIO_RESULT,
            )
        }
        self.subscribe(topics.TRAJECTORY, self.on_trajectory)
        host.create_service(topics.NEXT_SCENARIO.name, topics.NEXT_SCENARIO.srvtype, self.on_next_scenario)
        self.timer(p.poll_period_s, self.on_poll, steady=True)
        self.log.info('%d scenario(s) from %s/%s', len(self.refs), p.data_dir, p.split)

    def _publish(self, topic, msg) -> None:
        self.pubs[topic.name].publish(msg)

    def _publish_clock(self, time_us: int) -> None:
        if time_us != self.last_clock_us:
            self._publish(topics.CLOCK, codecs.clock_msg(time_us))
            self.last_clock_us = time_us

    # --- readiness --------------------------------------------------------------------------------

    def not_ready(self, token: str | None = None) -> list[str]:
        """What the graph still lacks: nodes not up (or not acknowledging ``token``), unmatched topics."""
        missing = self.readiness.missing(self.wait_for_nodes, token)
        if token is None:
            for name, pub in self.pubs.items():
                need = (self.params.min_subscriptions if name in FRAME_TOPICS else 0) + self.params.wait_for_recorder
                if pub.subscription_count() < need:
                    missing.append(f'{name} ({pub.subscription_count()}/{need} subscriptions)')
        return missing

    def _waiting(self, missing: list[str], what: str) -> bool:
        """Log what is missing every 5 s; past ``ready_timeout_s`` give up (True: stop waiting)."""
        now = self.host.steady_s()
        if now - self.waiting_since > self.params.ready_timeout_s:
            self.log.error('%s: still missing after %.1f s: %s', what, self.params.ready_timeout_s, ', '.join(missing))
            self.host.request_shutdown(f'graph not ready: {", ".join(missing)}', failed=True)
            return True
        if now - self.last_wait_log >= 5.0:
            self.log.info('%s: waiting for %s', what, ', '.join(missing))
            self.last_wait_log = now
        return False

    def _close(self, reason: str) -> None:
        """Stop once the results are acknowledged (the last one must not die with the process)."""
        self.closing = (reason, self.host.steady_s())

    # --- scenario lifecycle -----------------------------------------------------------------------

    def on_next_scenario(self, request):
        response = 'std_srvs/srv/Trigger_Response'
        if self.loop is not None:
            return make(response, success=False, message=f'scenario {self.loop.scenario.token} is still running')
        if self.next_index >= len(self.refs):
            return make(response, success=False, message='no scenarios left')
        missing = self.not_ready()
        if missing:
            return make(response, success=False, message='graph not ready: ' + ', '.join(missing))
        self.waiting_for_trigger = False
        self.start_next()
        if self.loop is None:
            return make(response, success=False, message='none of the remaining scenarios loads (see the log)')
        return make(response, success=True, message=f'started scenario {self.loop.scenario.token}')

    def start_next(self) -> None:
        """Start the next scenario that loads; a scenario that does not is logged and skipped."""
        while self.loop is None:
            if self.next_index >= len(self.refs):
                self.waiting_for_trigger = True
                if self.params.shutdown_when_done:
                    self._close(f'all {len(self.refs)} scenario(s) done')
                return
            ref = self.refs[self.next_index]
            self.next_index += 1
            try:
                self.loop = ClosedLoop(load_scenario(ref, self.maps_root))
            except LiloError as err:
                self.log.error('scenario %s skipped: %s', ref.token, err)
        scenario = self.loop.scenario
        t0 = scenario.time_us_at(0)
        self.log.info(
            'scenario %d/%d: %s (%s)', self.next_index, len(self.refs), scenario.token, scenario.scenario_type
        )
        self._publish_clock(t0)
        self._publish(
            topics.MAP, codecs.map_reference_to_msg(scenario.token, str(self.maps_root), scenario.map_name, t0)
        )
        self._publish(
            topics.ROUTE,
            codecs.route_to_msg(
                codecs.RouteInfo(
                    scenario.token,
                    scenario.scenario_type,
                    scenario.log_name,
                    list(scenario.route_roadblock_ids),
                    scenario.mission_goal,
                    self._iterations(),
                    t0,
                )
            ),
        )
        for k in range(scenario.history_len):
            t = int(scenario.timestamps_us[k])
            self._publish(topics.EGO_STATE, codecs.ego_state_to_msg(scenario.ego_states[k].with_time(t)))
            self._publish(topics.TRACKED_OBJECTS, codecs.tracked_objects_to_msg(scenario.tracked_objects[k], t))
            self._publish(topics.TRAFFIC_LIGHTS, codecs.traffic_lights_to_msg(scenario.traffic_lights[k], t))
        self.awaiting_ack = bool(self.wait_for_nodes)
        self.waiting_since = self.host.steady_s()
        if not self.awaiting_ack:
            self.publish_iteration()

    def _iterations(self) -> int:
        total = self.loop.scenario.num_iterations - 1
        return min(total, self.params.max_iterations) if self.params.max_iterations else total

    def publish_iteration(self) -> None:
        loop = self.loop
        t = loop.now_us
        ego = loop.ego.with_time(t)
        self.trajectory = None
        self._publish_clock(t)
        self._publish(topics.EGO_STATE, codecs.ego_state_to_msg(ego))
        self._publish(topics.EGO_ODOMETRY, codecs.ego_state_to_odometry(ego))
        self._publish(
            topics.TRACKED_OBJECTS, codecs.tracked_objects_to_msg(loop.scenario.objects_at(loop.iteration), t)
        )
        self._publish(topics.TRAFFIC_LIGHTS, codecs.traffic_lights_to_msg(loop.scenario.lights_at(loop.iteration), t))
        self.published_at = self.host.steady_s()

    # --- ticking ----------------------------------------------------------------------------------

    def on_trajectory(self, msg) -> None:
        if self.loop is not None and codecs.stamp_us(msg) == self.loop.now_us:
            self.trajectory = codecs.msg_to_trajectory(msg)
            self.trajectory_meta = (msg.planner_name, msg.behavior_name, msg.behavior_hash)

    def on_poll(self) -> None:
        now = self.host.steady_s()
        if self.closing is not None:
            reason, since = self.closing
            if self.pubs[topics.SCENARIO_RESULT.name].wait_for_all_acked(0.0):
                self.host.request_shutdown(reason)
            elif now - since > self.params.result_ack_timeout_s:
                self.host.request_shutdown(
                    f'{reason}, but the scenario results were not acknowledged within '
                    f'{self.params.result_ack_timeout_s:.1f} s',
                    failed=True,
                )
            return
        if self.loop is None:
            if not self.waiting_for_trigger:
                missing = self.not_ready()
                if not missing:
                    self.start_next()
                else:
                    self._waiting(missing, 'first scenario' if self.next_index == 0 else 'next scenario')
            return
        loop = self.loop
        if self.awaiting_ack:
            missing = self.not_ready(loop.scenario.token)
            if missing:
                self._waiting(missing, f'scenario {loop.scenario.token}')
                return
            self.awaiting_ack = False
            self.publish_iteration()
            return
        if self.trajectory is None:
            if now - self.published_at < self.params.trajectory_timeout_s:
                return
            self.log.warning(
                'iteration %d: no trajectory within %.3f s; braking', loop.iteration, self.params.trajectory_timeout_s
            )
            loop.brake()
        else:
            try:
                loop.check(self.trajectory)
            except LiloError as err:
                self.log.warning('iteration %d: invalid trajectory (%s); braking', loop.iteration, err)
                loop.brake()
            else:
                loop.step(self.trajectory)
        if loop.iteration >= self._iterations():
            self.finish()
        else:
            self.publish_iteration()

    def finish(self) -> None:
        """Score and report the scenario, then go on; a scenario whose scoring fails is a failed record (with
        ``output_dir``) and an error naming it, never a lost result or a stopped graph."""
        loop, self.loop = self.loop, None
        try:
            self._report(loop)
        except Exception as err:
            scenario = loop.scenario
            reason = str(err) if isinstance(err, LiloError) else f'{type(err).__name__}: {err}'
            self.log.error('scenario %s failed: %s', scenario.token, reason)
            if self.params.output_dir:
                planner = self.trajectory_meta[0] or 'unknown'
                base = identity(planner, scenario.token, scenario.scenario_type, scenario.log_name, scenario.map_name)
                write_result(Path(self.params.output_dir), failed_record(base, reason))
        self._advance()

    def _report(self, loop: ClosedLoop) -> None:
        scenario = loop.scenario
        planner_name, behavior_name, behavior_hash = self.trajectory_meta
        self.last_history = loop.history(planner_name or 'unknown')
        metrics = compute_metrics(self.last_history, scenario)
        result = codecs.ScenarioResultData(
            scenario.token,
            scenario.scenario_type,
            scenario.log_name,
            planner_name,
            to_percent(metrics['score']),
            {k: float(v) for k, v in metrics['scores'].items() if v is not None},
            loop.iteration,
            loop.fallback_ticks,
            behavior_name,
            behavior_hash,
            self.last_clock_us,
        )
        self.results.append(result)
        self._publish(topics.SCENARIO_RESULT, codecs.scenario_result_to_msg(result))
        self.log.info(
            'scenario %s (%s): score %.2f%s',
            scenario.token,
            scenario.scenario_type,
            result.score,
            f', {loop.fallback_ticks} braking tick(s)' if loop.fallback_ticks else '',
        )
        if self.params.output_dir:
            record = ok_record(
                planner_name or 'unknown',
                scenario,
                self.last_history,
                metrics,
                behavior=f'{behavior_name}@{behavior_hash}',
                iterations=loop.iteration,
                fallback_ticks=loop.fallback_ticks,
            )
            write_result(Path(self.params.output_dir), record)

    def _advance(self) -> None:
        if self.params.auto_advance:
            self.start_next()
        else:
            self.waiting_for_trigger = True
            if self.next_index >= len(self.refs) and self.params.shutdown_when_done:
                self._close(f'all {len(self.refs)} scenario(s) done')


def main(args=None) -> int:
    from lilo_common.runtime.rclpy_host import main_for

    return main_for(SimBridgeNode, args)


if __name__ == '__main__':  # python -m lilo_sim_bridge.sim_bridge_node --ros-args --params-file FILE
    raise SystemExit(main())
