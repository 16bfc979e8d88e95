"""When a behavior command takes effect (lilo_planner.command_timing): from the frame it was decided on, whenever
it arrives, and, in lockstep, with each decision frame waiting for its decision."""

from lilo_planner.command_timing import CommandTiming

START = 1_000_000
TICK = 100_000


def frame(k: int) -> int:
    return START + k * TICK


def test_a_command_for_a_frame_not_planned_yet_drives_that_frame():
    timing = CommandTiming()
    timing.reset(START)
    timing.planned_frame(frame(0), 0)
    assert timing.command(frame(2), 'b') is None  # decided on frame 2, which is not planned yet
    assert timing.due_command(frame(1)) is None  # frame 1 keeps the old behavior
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
    assert not timing.blocked(frame(0), 0)
    timing.planned_frame(frame(0), 0)
    assert not timing.blocked(frame(1), 1)


def test_in_lockstep_each_decision_frame_waits_for_its_decision():
    timing = CommandTiming(decision_period_s=0.3)
    timing.reset(START)
    assert timing.blocked(frame(0), 0) and timing.blocked(frame(0), 0)  # the start: frame 0 waits
    assert timing.command(frame(0), 'b') is None  # held for frame 0, which it now releases
    assert not timing.blocked(frame(0), 0) and timing.due_command(frame(0)) == 'b'
    timing.planned_frame(frame(0), 0)
    for k in (1, 2):
        assert not timing.blocked(frame(k), k)
        timing.planned_frame(frame(k), k)
    assert timing.blocked(frame(3), 3)  # 0.3 s after the last decision: the next one is due on frame 3
    assert timing.command(frame(3), 'c') is None and not timing.blocked(frame(3), 3)
    assert timing.due_command(frame(3)) == 'c'


def test_a_decision_that_never_comes_ends_the_wait_when_sim_bridge_goes_on():
    timing = CommandTiming(decision_period_s=15.0)
    timing.reset(START)
    assert timing.blocked(frame(0), 0)
    assert not timing.blocked(frame(1), 1) and timing.missed == frame(0)  # sim_bridge braked through frame 0
    timing.planned_frame(frame(1), 1)
    assert not timing.blocked(frame(2), 2)
    timing.reset(START)  # the next scenario waits again
    assert timing.blocked(frame(0), 0) and timing.missed is None
