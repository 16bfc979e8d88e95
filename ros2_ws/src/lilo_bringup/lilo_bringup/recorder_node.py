"""recorder node: every topic of the graph, received over the middleware, written to a rosbag2 (MCAP).

What ``scripts/bringup.sh --ros --record BAG`` starts beside the nodes: a subscriber like any other, so the
bag holds what the middleware delivered (not what a lockstep tap saw), in the same format and on the same
sim-time timeline as the lockstep recorder's bags (:class:`lilo_common.runtime.recorder.BagRecorder`:
storage MCAP with zstd chunks, metadata version 9, ``ros_distro: jazzy``, log time = the newest ``/clock``
received, shifted per scenario where ``/clock`` jumps back). The replay tests and both independent readers
(the mcap library, rosbags) read it like the committed bags. It needs no rosbag2 (the pip route has none).

Each topic is subscribed with its contract QoS (:mod:`lilo_common.runtime.topics`), so latched topics
deliver what was published before the recorder matched; a deeper reader history than the writers' keeps a
busy recorder from losing samples of the streams. The bag is closed (and appears under its name) when the
node stops, on SIGINT as bringup stops it.
"""

from __future__ import annotations

from dataclasses import replace

from lilo_common.errors import ConfigError
from lilo_common.runtime import topics
from lilo_common.runtime.host import LiloNode
from lilo_common.runtime.parameters import ParamSpec
from lilo_common.runtime.recorder import BagRecorder

#: Reader history of every recorded topic (at least): the writers keep 50 samples of a stream.
READER_DEPTH = 200


class RecorderNode(LiloNode):
    NAME = 'recorder_node'
    PACKAGE = 'lilo_bringup'
    PARAMETERS = (
        ParamSpec('bag', str, 'the rosbag2 folder to write (must not exist yet)'),
        ParamSpec('exclude_topics', str, 'comma-separated topics left out of the bag'),
    )

    def __init__(self, host):
        super().__init__(host)
        if not self.params.bag:
            raise ConfigError(f'{self.NAME}: parameter bag is empty; pass -p bag:=FOLDER')
        exclude = {name.strip() for name in self.params.exclude_topics.split(',') if name.strip()}
        unknown = sorted(exclude - {t.name for t in topics.TOPICS})
        if unknown:
            raise ConfigError(f'{self.NAME}: exclude_topics names no topic of the graph: {unknown}')
        self.recorder = BagRecorder(self.params.bag, exclude=exclude)
        for topic in topics.TOPICS:
            if topic.name in exclude:
                continue
            qos = replace(topic.qos, depth=max(topic.qos.depth, READER_DEPTH))
            host.create_subscription(
                topic.name,
                topic.msgtype,
                lambda msg, t=topic: self.recorder.record(t.name, t.msgtype, msg, 0, t.qos),
                qos,
            )

    def close(self) -> None:
        self.recorder.close()
        self.log.info('bag %s: %d messages', self.params.bag, self.recorder.count)


def main(args=None) -> int:
    from lilo_common.runtime.rclpy_host import main_for

    return main_for(RecorderNode, args)


if __name__ == '__main__':  # python -m lilo_bringup.recorder_node --ros-args --params-file FILE -p bag:=DIR
    raise SystemExit(main())
