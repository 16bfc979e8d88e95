"""Ctrl-C or SIGTERM during an experiment's memory step stops the experiment as interrupted (issue 25).

The experiments run ``lilo memory add|evolve|outcomes`` in process (:mod:`lilo_bringup.experiments.memory_steps`);
the CLI turns the interrupt into exit 130 there, which the step reported as a failed command, so a SIGTERM'd
``lilo experiment`` exited 2 with ``error: `lilo memory add ...` failed (exit 130)``.
"""

from __future__ import annotations

import pytest

from lilo_bringup.experiments import memory_steps
from lilo_bringup.experiments.common import Experiment, Sizes
from lilo_memory.bank import MemoryBank
from lilo_memory.evolve import CachedSimulator
from lilo_scenarios.generate import generate_split

TYPE = 'stationary_in_traffic'


def test_an_interrupt_in_a_memory_step_stops_the_experiment_as_interrupted(tmp_path, monkeypatch):
    def interrupted(self, behaviors, tokens):
        raise KeyboardInterrupt  # Ctrl-C (or SIGTERM, the same under the CLI) while the default drives run

    data = tmp_path / 'data'
    generate_split('train', data, per_type=1, types=(TYPE,), workers=1)
    exp = Experiment('main', tmp_path, data, Sizes({'train': 1}, types=[TYPE]), workers=1)
    path = memory_steps.init(exp, tmp_path / 'memory.db')
    monkeypatch.setattr(CachedSimulator, 'scores', interrupted)
    with pytest.raises(KeyboardInterrupt):
        memory_steps.add(exp, path, 'train')
    with MemoryBank.open(path, readonly=True) as bank:
        assert len(bank) == 1 and bank.undriven() == bank.tokens  # committed; the rerun drives it
