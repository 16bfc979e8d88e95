"""viz node: the graph as Foxglove / RViz see it — ``/tf`` (map -> base_link) and the scene as markers.

A thin adapter over :mod:`lilo_common.visualization`. It observes the graph's own topics (map reference,
route, ego state, tracked objects, the planner's trajectory and active behavior, the behavior command's
rationale) rather than living inside sim_bridge: on a vehicle the frames come from real perception, not the
simulator, and a separate node keeps the display's cost out of the simulator's tick and can be left out.
Map markers are published (latched) at each scenario's first frame, scene markers with each trajectory.
"""

from __future__ import annotations

from lilo_common.maps.map_api import get_map_api
from lilo_common.messages import codecs
from lilo_common.runtime import topics
from lilo_common.runtime.host import LiloNode
from lilo_common.runtime.parameters import ParamSpec
from lilo_common.runtime.readiness import Readiness
from lilo_common.visualization import ego_transform, map_markers, scene_markers


class VizNode(LiloNode):
    NAME = 'viz_node'
    PACKAGE = 'lilo_bringup'
    PARAMETERS = (ParamSpec('map_radius_m', float, 'metres of map drawn around the first ego pose', 10.0, 2000.0),)

    def __init__(self, host):
        super().__init__(host)
        pub = host.create_publisher
        self.tf_pub = pub(topics.TF.name, topics.TF.msgtype, topics.TF.qos)
        self.scene_pub = pub(topics.SCENE_MARKERS.name, topics.SCENE_MARKERS.msgtype, topics.SCENE_MARKERS.qos)
        self.map_pub = pub(topics.MAP_MARKERS.name, topics.MAP_MARKERS.msgtype, topics.MAP_MARKERS.qos)
        self.map_ref = None
        self.route: codecs.RouteInfo | None = None
        self.map_drawn = ''
        self.egos: dict[int, object] = {}
        self.objects: dict[int, object] = {}
        self.behavior = ''
        self.rationale: dict[str, str] = {}
        for topic, handler in (
            (topics.MAP, self.on_map),
            (topics.ROUTE, self.on_route),
            (topics.EGO_STATE, self.on_ego),
            (topics.TRACKED_OBJECTS, self.on_objects),
            (topics.TRAJECTORY, self.on_trajectory),
            (topics.ACTIVE_BEHAVIOR, self.on_active),
            (topics.BEHAVIOR_COMMAND, self.on_command),
        ):
            self.subscribe(topic, handler)
        Readiness(host).up()

    def on_map(self, msg) -> None:
        self.map_ref = (msg.map_root, msg.map_name)

    def on_route(self, msg) -> None:
        self.route = codecs.msg_to_route(msg)
        self.egos.clear()
        self.objects.clear()

    def on_ego(self, msg) -> None:
        ego = codecs.msg_to_ego_state(msg)
        self.egos[ego.time_us] = ego
        self.tf_pub.publish(ego_transform(ego))
        route = self.route
        if route is not None and self.map_ref is not None and self.map_drawn != route.scenario_token:
            self.map_drawn = route.scenario_token
            self.map_pub.publish(
                map_markers(
                    get_map_api(*self.map_ref),
                    (ego.x, ego.y),
                    route.roadblock_ids,
                    ego.time_us,
                    self.params.map_radius_m,
                )
            )

    def on_objects(self, msg) -> None:
        self.objects[codecs.stamp_us(msg)] = codecs.msg_to_tracked_objects(msg)

    def on_active(self, msg) -> None:
        data = codecs.msg_to_behavior_command(msg)
        self.behavior = f'{data.name} ({data.source})'
        self.rationale.setdefault(data.name, data.rationale)

    def on_command(self, msg) -> None:
        data = codecs.msg_to_behavior_command(msg)
        self.rationale[data.name] = data.rationale

    def on_trajectory(self, msg) -> None:
        t = codecs.stamp_us(msg)
        ego, objects = self.egos.get(t), self.objects.get(t)
        if ego is None or objects is None:
            return
        # keep only this tick's and later frames
        for store in (self.egos, self.objects):
            for old in [k for k in store if k < t]:
                del store[old]
        name = self.behavior.split(' ')[0]
        text = self.behavior + (f': {self.rationale[name]}' if self.rationale.get(name) else '')
        self.scene_pub.publish(scene_markers(ego, objects, codecs.msg_to_trajectory(msg), text))


def main(args=None) -> int:
    from lilo_common.runtime.rclpy_host import main_for

    return main_for(VizNode, args)


if __name__ == '__main__':  # python -m lilo_bringup.viz_node --ros-args --params-file FILE
    raise SystemExit(main())
