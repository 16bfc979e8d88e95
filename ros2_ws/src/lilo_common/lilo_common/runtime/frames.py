"""Reassemble the simulator's per-frame stream into what planners and perception take as input.

sim_bridge publishes each frame as three stamped messages (ego state, tracked objects, traffic lights),
the scenario's logged history first and then one frame per tick; the route message (latched) opens a
scenario. :class:`FrameAssembler` pairs the three by stamp (like message_filters' exact-time
synchronizer), keeps the planner's rolling window of the last ``HISTORY_BUFFER_SIZE`` frames, and numbers
the frames from the route's first iteration, so a node rebuilds exactly the ``PlannerInput`` the
simulator core would have passed.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

from lilo_common.messages import codecs
from lilo_common.planning import HISTORY_BUFFER_SIZE, PlannerInput
from lilo_common.state import EgoState, TrackedObjects, TrafficLights

#: Partial frames kept while waiting for their other parts (older ones are dropped): room for a whole
#: history burst whose three topics arrive one topic after the other.
MAX_PENDING = 64


@dataclass
class Frame:
    time_us: int
    ego: EgoState
    objects: TrackedObjects
    lights: TrafficLights


class FrameAssembler:
    """Feed the three frame topics and the route; read complete frames and planner inputs."""

    def __init__(self, window: int = HISTORY_BUFFER_SIZE):
        self.route: codecs.RouteInfo | None = None
        self._window: deque[Frame] = deque(maxlen=window)
        self._early: deque[Frame] = deque(maxlen=window)
        self._pending: dict[int, dict] = {}
        self._iteration = -1

    def reset(self, route: codecs.RouteInfo) -> None:
        """A new scenario begins: drop the previous one's frames, keep the new one's that came first.

        On a ROS graph the route and the frames travel on different topics, so the history burst may
        overtake the route; frames completed while no scenario was running (before any route, or after the
        previous scenario's last iteration) are the next scenario's and are kept if not newer than its start.
        """
        self.route = route
        self._window.clear()
        self._window.extend(f for f in self._early if f.time_us <= route.time_us)
        self._early.clear()
        self._pending = {t: parts for t, parts in self._pending.items() if t <= route.time_us}
        self._iteration = sum(f.time_us >= route.time_us for f in self._window) - 1

    def add_ego(self, msg) -> Frame | None:
        return self._add(codecs.stamp_us(msg), 'ego', codecs.msg_to_ego_state(msg))

    def add_objects(self, msg) -> Frame | None:
        return self._add(codecs.stamp_us(msg), 'objects', codecs.msg_to_tracked_objects(msg))

    def add_lights(self, msg) -> Frame | None:
        return self._add(codecs.stamp_us(msg), 'lights', codecs.msg_to_traffic_lights(msg))

    @property
    def running(self) -> bool:
        """A scenario is open and its last iteration has not arrived yet."""
        return self.route is not None and self._iteration < self.route.num_iterations - 1

    def _add(self, time_us: int, part: str, value) -> Frame | None:
        parts = self._pending.setdefault(time_us, {})
        parts[part] = value
        if len(parts) < 3:
            while len(self._pending) > MAX_PENDING:
                self._pending.pop(min(self._pending))
            return None
        del self._pending[time_us]
        frame = Frame(time_us, parts['ego'], parts['objects'], parts['lights'])
        if not self.running:
            self._early.append(frame)
            return None
        if self._window and time_us <= self._window[-1].time_us:
            return None  # a stale or repeated frame
        self._window.append(frame)
        if time_us >= self.route.time_us:
            self._iteration += 1
        return frame

    @property
    def latest(self) -> Frame | None:
        return self._window[-1] if self._window else None

    @property
    def iteration(self) -> int:
        """Iteration of the latest frame (negative while only history has arrived)."""
        return self._iteration

    def planner_input(self) -> PlannerInput | None:
        """The input for the latest frame, once it is a simulated iteration (not history)."""
        if not self._window or self._iteration < 0:
            return None
        frames = list(self._window)
        return PlannerInput(
            iteration=self._iteration,
            time_us=frames[-1].time_us,
            ego_history=[f.ego for f in frames],
            observation_history=[f.objects for f in frames],
            traffic_lights=frames[-1].lights,
        )
