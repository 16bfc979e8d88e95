"""The graph's readiness handshake: nodes announce that they are up and that they are ready for a scenario.

On a ROS graph a node's subscriptions match asynchronously and its first callbacks may be slow (a cold numba
cache makes the first PDM-Closed call take seconds); a simulator that starts ticking at once would brake
through those ticks and score differently from the lockstep host. So every node publishes
``lilo_msgs/NodeReady`` (latched, one sample per node) once it is constructed and again for each scenario
once it has what the scenario needs; sim_bridge publishes the scenario's map, route and history, and starts
its first iteration only when each node it waits for has acknowledged that scenario.
"""

from __future__ import annotations

from lilo_common.messages import codecs
from lilo_common.messages.typestore import make
from lilo_common.runtime import topics
from lilo_common.runtime.host import NodeHost

NODE_READY = topics.READY.msgtype


class Readiness:
    """A node's readiness publisher: :meth:`up` after construction, :meth:`scenario` per scenario.

    "Up" is stamped with the system clock: a ``use_sim_time`` node comes up before sim_bridge's first /clock,
    when its ROS clock still reads 0 (1970). A scenario acknowledgement is stamped with the node's clock (the
    scenario's time, which its first /clock set)."""

    def __init__(self, host: NodeHost):
        self.host = host
        self._pub = host.create_publisher(topics.READY.name, topics.READY.msgtype, topics.READY.qos)

    def up(self, warmup_s: float = 0.0, detail: str = '') -> None:
        self._publish('', warmup_s, detail, self.host.wall_us())

    def scenario(self, token: str, warmup_s: float = 0.0, detail: str = '') -> None:
        self._publish(token, warmup_s, detail, self.host.now_us())

    def _publish(self, token: str, warmup_s: float, detail: str, stamp_us: int) -> None:
        self._pub.publish(
            make(
                NODE_READY,
                stamp=codecs.time_msg(stamp_us),
                node=self.host.name,
                scenario_token=token,
                warmup_s=float(warmup_s),
                detail=detail,
            )
        )
        if warmup_s > 0 or detail:
            self.host.logger.info('ready%s (%.2f s warm-up) %s', f' for {token}' if token else '', warmup_s, detail)


class ReadinessTracker:
    """sim_bridge's view: the last announcement of every node, and who is still missing for a scenario."""

    def __init__(self, host: NodeHost):
        self.last: dict[str, tuple[str, float]] = {}
        host.create_subscription(topics.READY.name, topics.READY.msgtype, self.on_ready, topics.READY_READER_QOS)

    def on_ready(self, msg) -> None:
        self.last[msg.node] = (msg.scenario_token, float(msg.warmup_s))

    def missing(self, nodes: list[str], token: str | None = None) -> list[str]:
        """The ``nodes`` not up yet (``token`` None) or that have not acknowledged scenario ``token``."""
        if token is None:
            return [n for n in nodes if n not in self.last]
        return [n for n in nodes if self.last.get(n, ('',))[0] != token]
