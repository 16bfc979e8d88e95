"""--resume and LiloDriver's memory (issue 25): results are keyed by the memory's content, not its path, and by
the code that decides with it."""

from __future__ import annotations

import json

import pytest

from lilo_bringup.lilodriver.factory import check_decision_code, current_memory
from lilo_common.cli import main
from lilo_common.errors import ConfigError
from lilo_encoder.checkpoint import default_checkpoint_path
from lilo_memory.bank import MemoryBank, SimResult
from lilo_memory.operations import add_from_dataset, init_memory
from lilo_planner.behavior import get_preset
from lilo_sim_bridge.evaluation.results import load_finished

TYPES = ['following_lane_with_lead', 'stationary_in_traffic']


def test_resume_reuses_lilodriver_results_only_of_the_same_memory_content_and_decision_code(
    small_dataset, tmp_path, capsys, monkeypatch
):
    memory, out = tmp_path / 'm.db', tmp_path / 'out'
    with init_memory(memory, default_checkpoint_path()) as bank:
        add_from_dataset(bank, small_dataset, 'val14', types=TYPES, per_type=1, simulate=False)
    argv = ['eval', '--planner', 'lilodriver', '--memory', str(memory), '--reasoner', 'memory_vote']
    argv += ['--data', str(small_dataset), '--split', 'val14', '--types', TYPES[1], '--out', str(out)]
    argv += ['--workers', '1', '--resume']

    def record() -> tuple[dict, int]:
        ((token, rec),) = load_finished(out, 'lilodriver').items()
        return rec, (out / 'scenarios' / 'lilodriver' / f'{token}.json').stat().st_mtime_ns

    assert main(argv) == 0
    first, written = record()
    with MemoryBank.open(memory, readonly=True) as bank:
        digest = bank.digest()
    assert first['status'] == 'ok' and first['planner_options']['memory_digest'] == digest
    assert main(argv) == 0
    assert record() == (first, written)  # the same memory: the result is reused, not simulated again

    with MemoryBank.open(memory) as bank:  # the memory learns something under the same path
        token = bank.tokens[0]
        bank.put_results([SimResult(token, get_preset('default'), bank.code_version, 'ok', 90.0, {})])
        changed = bank.digest()
    assert changed != digest
    assert main(argv) == 0
    again, _ = record()
    assert again['planner_options']['memory_digest'] == changed
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])['num_scenarios'] == 1
    with pytest.raises(ConfigError, match='changed since this evaluation started'):
        current_memory(str(memory), digest)

    # the same memory, other decision code (the rule, the reasoner, the encoder): a new result, not the old one
    from lilo_memory import code_version

    assert again['planner_options']['decision_code'] == code_version.decision_version()
    monkeypatch.setattr(code_version, 'decision_version', lambda: 'another-rule')
    assert main(argv) == 0
    rerun, _ = record()
    assert rerun['planner_options']['decision_code'] == 'another-rule'
    with pytest.raises(ConfigError, match='decision code another-rule, the evaluation started with abc'):
        check_decision_code('abc')
