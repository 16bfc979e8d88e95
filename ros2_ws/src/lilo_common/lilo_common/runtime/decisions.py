"""When the reasoner decides, on frame stamps alone, so that both ends of the lockstep decision wait agree.

The reasoner decides on a scenario's first frame that has its motion description and its retrieval, then on
the first frame ``period_s`` of sim time after the last decision's frame. A planner that waits for each
decision before planning the frame decided on (the lockstep host and lockstep over DDS:
``lilo_planner.planner_node``) has to know those frames without being told, so it keeps the same schedule from
the same inputs: the scenario start and the stamps of the decisions it receives.
"""

from __future__ import annotations


class DecisionSchedule:
    """Due at a scenario's first frame (after :meth:`reset`), then ``period_s`` after each decided frame."""

    def __init__(self, period_s: float):
        self.period_us = int(round(period_s * 1e6))
        self.next_due_us: int | None = None

    def reset(self) -> None:
        self.next_due_us = None

    def due(self, frame_us: int) -> bool:
        return self.next_due_us is None or frame_us >= self.next_due_us

    def decided(self, frame_us: int) -> None:
        self.next_due_us = frame_us + self.period_us
