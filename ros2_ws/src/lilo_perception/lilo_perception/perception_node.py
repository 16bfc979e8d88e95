"""perception node: scene tensors and the motion description of every simulated frame.

A thin adapter: frames from the sim_bridge stream (:class:`FrameAssembler`) go through
:func:`lilo_perception.scene_messages.frame_scene` and
:func:`lilo_perception.motion_description.describe_scene`; nothing is computed here. It acknowledges each
scenario on ``/lilo/graph/ready`` once the route and the map index are in.
"""

from __future__ import annotations

from lilo_common.maps.map_api import get_map_api
from lilo_common.messages import codecs
from lilo_common.runtime import topics
from lilo_common.runtime.frames import FrameAssembler
from lilo_common.runtime.host import LiloNode
from lilo_common.runtime.parameters import ParamSpec
from lilo_common.runtime.readiness import Readiness
from lilo_perception.config import load_config
from lilo_perception.map_index import map_index_for
from lilo_perception.motion_description import describe_scene
from lilo_perception.scene_messages import frame_scene, scene_to_data


class PerceptionNode(LiloNode):
    NAME = 'perception_node'
    PACKAGE = 'lilo_perception'
    PARAMETERS = (
        ParamSpec('perception_config', str, 'perception YAML (shapes, radius); empty: the packaged default'),
        ParamSpec('publish_description', bool, 'also publish the textual motion description'),
    )

    def __init__(self, host):
        super().__init__(host)
        self.config = load_config(self.params.perception_config or None)
        self.frames = FrameAssembler(window=self.config.history_steps)
        self.map_ref = None
        self.map_token = ''
        self.index = None
        self.tensors_pub = host.create_publisher(
            topics.SCENE_TENSORS.name, topics.SCENE_TENSORS.msgtype, topics.SCENE_TENSORS.qos
        )
        self.description_pub = host.create_publisher(
            topics.MOTION_DESCRIPTION.name, topics.MOTION_DESCRIPTION.msgtype, topics.MOTION_DESCRIPTION.qos
        )
        for topic, handler in (
            (topics.ROUTE, self.on_route),
            (topics.MAP, self.on_map),
            (topics.EGO_STATE, self.frames.add_ego),
            (topics.TRACKED_OBJECTS, self.frames.add_objects),
            (topics.TRAFFIC_LIGHTS, self.frames.add_lights),
        ):
            self.subscribe(topic, self._wrap(handler))
        self.readiness = Readiness(host)
        self.readiness.up()

    def _wrap(self, handler):
        def callback(msg):
            frame = handler(msg)
            if frame is not None and self.frames.iteration >= 0:
                self.process(frame)

        return callback

    def on_route(self, msg):
        self.frames.reset(codecs.msg_to_route(msg))
        self.acknowledge()

    def on_map(self, msg):
        ref = (msg.map_root, msg.map_name)
        if ref != self.map_ref:
            self.map_ref = ref
            self.index = map_index_for(
                get_map_api(msg.map_root, msg.map_name), self.config.dense_spacing_m, self.config.crosswalk_points
            )
        self.map_token = msg.scenario_token
        self.acknowledge()

    def acknowledge(self) -> None:
        route = self.frames.route
        if route is not None and self.index is not None and route.scenario_token == self.map_token:
            self.readiness.scenario(route.scenario_token)

    def process(self, frame) -> None:
        if self.index is None:
            self.log.warning('frame %d before any map reference; skipped', frame.time_us)
            return
        route = self.frames.route
        scene = frame_scene(self.index, self.frames, frame.lights, self.config)
        self.tensors_pub.publish(codecs.scene_tensors_to_msg(scene_to_data(scene, route.scenario_token, frame.time_us)))
        if self.params.publish_description:
            self.description_pub.publish(
                codecs.motion_description_to_msg(
                    route.scenario_token, frame.time_us, describe_scene(scene, self.config)
                )
            )


def main(args=None) -> int:
    from lilo_common.runtime.rclpy_host import main_for

    return main_for(PerceptionNode, args)


if __name__ == '__main__':  # python -m lilo_perception.perception_node --ros-args --params-file FILE
    raise SystemExit(main())
