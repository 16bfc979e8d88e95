"""The reasoner's decision schedule, which the reasoner and the lockstep planner both keep."""

from lilo_common.runtime.decisions import DecisionSchedule


def test_due_at_the_first_frame_then_a_period_after_each_decided_frame():
    schedule = DecisionSchedule(15.0)
    assert schedule.due(5_000_000)  # the first frame that comes, whatever its stamp
    schedule.decided(5_000_000)
    assert not schedule.due(19_900_000) and schedule.due(20_000_000)
    schedule.decided(20_300_000)  # a later frame than due: the next period counts from it
    assert not schedule.due(35_200_000) and schedule.due(35_300_000)
    schedule.reset()
    assert schedule.due(0)
