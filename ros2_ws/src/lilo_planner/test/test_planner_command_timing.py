"""When a behavior command takes effect (lilo_planner.command_timing): from the frame after the one it was
decided on, whatever it arrives, and, in lockstep, with the frame after a decision frame waiting for it."""

from lilo_planner.command_timing import CommandTiming

START = 1_000_000
TICK = 100_000


def frame(k: int) -> int:
    return START + k * TICK


def test_a_command_for_a_frame_not_planned_yet_waits_for_the_next_frame():
    timing = CommandTiming()
    timing.reset(START)
    timing.planned_frame(frame(0), 0)
    assert timing.command(frame(1), 'b') is None  # decided on frame 1, which is not planned yet
    assert timing.due_command(frame(1)) is None  # frame 1 itself keeps the old behavior
    timing.planned_frame(frame(1), 1)
    assert timing.due_command(frame(2)) == 'b' and timing.due_command(frame(3)) is None


def test_a_command_for_a_planned_frame_or_from_before_the_scenario_applies_at_once():
    timing = CommandTiming()
    assert timing.command(0, 'operator') == 'operator'  # no scenario yet
    timing.reset(START)
    assert timing.command(0, 'operator') == 'operator'  # stamped before the scenario
    timing.planned_frame(frame(0), 0)
    assert timing.command(frame(0), 'b') == 'b'  # its frame planned: the next one takes it


def test_without_a_period_nothing_waits():
    timing = CommandTiming()
    timing.reset(START)
    timing.planned_frame(frame(0), 0)
    assert not timing.blocked(1)


def test_in_lockstep_the_frame_after_each_decision_frame_waits_for_its_decision():
    timing = CommandTiming(decision_period_s=0.3)
    timing.reset(START)
    timing.planned_frame(frame(0), 0)
    assert timing.blocked(1)
    assert timing.command(frame(0), 'b') == 'b' and not timing.blocked(1)
    for k in (1, 2):
        timing.planned_frame(frame(k), k)
        assert not timing.blocked(k + 1)
    timing.planned_frame(frame(3), 3)  # 0.3 s after the last decision: the next one is due here
    assert timing.blocked(4)
    # a decision that comes before its frame is planned: held, and nothing waits for it
    timing.reset(START)
    assert timing.command(frame(0), 'c') is None
    timing.planned_frame(frame(0), 0)
    assert not timing.blocked(1) and timing.due_command(frame(1)) == 'c'


def test_a_decision_that_never_comes_ends_the_wait_when_sim_bridge_goes_on():
    timing = CommandTiming(decision_period_s=15.0)
    timing.reset(START)
    timing.planned_frame(frame(0), 0)
    assert timing.blocked(1)
    assert not timing.blocked(2) and timing.missed == frame(0)  # sim_bridge braked through frame 1
    timing.planned_frame(frame(2), 2)
    assert not timing.blocked(3)
    timing.reset(START)  # the next scenario waits again
    timing.planned_frame(frame(0), 0)
    assert timing.blocked(1) and timing.missed is None
