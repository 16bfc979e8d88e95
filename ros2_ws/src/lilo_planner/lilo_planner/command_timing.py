"""When a behavior command takes effect in the planner, and when a frame has to wait for one.

The reference is the direct run (``lilo_bringup.lilodriver.planner``): the decision on frame *t* drives frame
*t* and every frame after it, so the first frame of a scenario is already planned with the behavior chosen for
its scene (planned with the default instead, one frame can decide a scenario: a closing gap, a pedestrian). Under
DDS the command may arrive before the planner gets to *t* (its subscriptions are taken before the frame's in a
wait cycle), or several ticks late. :class:`CommandTiming` orders both cases the same way:

- a command stamped with a frame of this scenario that is not planned yet is held and applied just before that
  frame (or the first later one) is planned; any other command (its frame planned already, or an operator's
  stamped before the scenario) applies at once;
- with a decision period (``decision_period_s`` > 0: the lockstep host, and lockstep over DDS), each decision
  frame (:class:`lilo_common.runtime.decisions.DecisionSchedule`, the reasoner's own schedule) is planned only
  once its decision is in. sim_bridge waits for the frame's trajectory meanwhile (its lockstep
  ``trajectory_timeout_s``); when it gives up and sends a later frame, the wait ends for the rest of the
  scenario (:attr:`missed` says which frame's decision), so a dead reasoner costs one timeout, not one per
  tick. Without a period (a vehicle, real time) no frame waits: the behavior changes when the command comes.
"""

from __future__ import annotations

from typing import Any

from lilo_common.runtime.decisions import DecisionSchedule


class CommandTiming:
    def __init__(self, decision_period_s: float = 0.0):
        self.schedule = DecisionSchedule(decision_period_s) if decision_period_s > 0 else None
        self.reset(None)

    def reset(self, start_us: int | None) -> None:
        """A scenario starting at ``start_us`` (its first iteration): nothing planned, held or awaited."""
        self.start_us = start_us
        self.planned: tuple[int, int] | None = None  # (stamp, iteration) of the last planned frame
        self.held: tuple[int, Any] | None = None  # (stamp, command) waiting for its frame to be planned
        self.awaited: tuple[int, int] | None = None  # the decision frame that waits for its decision
        self.missed: int | None = None  # the decision frame the wait gave up on (no more waits this scenario)
        self.waiting = self.schedule is not None
        if self.schedule is not None:
            self.schedule.reset()

    def command(self, stamp_us: int, command: Any) -> Any:
        """A command arrived: returned when it applies now, else held (see the module doc)."""
        if self.start_us is None or stamp_us < self.start_us:
            return command
        if self.schedule is not None and self.schedule.due(stamp_us):
            self.schedule.decided(stamp_us)
            self.awaited = None
        if self.planned is not None and stamp_us <= self.planned[0]:
            return command
        self.held = (stamp_us, command)
        return None

    def blocked(self, stamp_us: int, iteration: int) -> bool:
        """Whether the frame (``stamp_us``, ``iteration``) waits for the decision due on it."""
        if not self.waiting or not self.schedule.due(stamp_us):
            return False
        if self.awaited is None:
            self.awaited = (stamp_us, iteration)
        if iteration == self.awaited[1]:
            return True
        self.missed, self.waiting = self.awaited[0], False  # sim_bridge went on without that frame's plan
        return False

    def due_command(self, stamp_us: int) -> Any:
        """The held command to apply before planning the frame stamped ``stamp_us``, if it is due by then."""
        if self.held is None or self.held[0] > stamp_us:
            return None
        command, self.held = self.held[1], None
        return command

    def planned_frame(self, stamp_us: int, iteration: int) -> None:
        self.planned = (stamp_us, iteration)
