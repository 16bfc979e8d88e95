"""`lilo reasoner decide` and `lilo reasoner standin` on a generated dataset."""

from __future__ import annotations

import json

import yaml

from lilo_common.cli import main as lilo_main
from lilo_common.dataset import load_split
from lilo_reasoner.config import LOCKSTEP
from lilo_reasoner.standin_memory import StandinMemory


def _decide(capsys, small_dataset, memory_file, *extra):
    token = load_split(small_dataset, 'val14', types=['waiting_for_pedestrian_to_cross'])[0].token
    # the test dataset holds val14 only; inspecting one decision there tunes nothing
    argv = ['reasoner', 'decide', '--memory', str(memory_file), '--data', str(small_dataset), '--split', 'val14']
    rc = lilo_main([*argv, '--scenario', token, '--json', *extra])
    out = capsys.readouterr().out
    assert rc == 0, out
    return token, json.loads(out)


def test_decide_prints_prompt_size_decision_rationale_and_latency(capsys, small_dataset, memory_file, tmp_path):
    # the lockstep waits (choice and rationale): the test checks the path, not this machine's load
    config = tmp_path / 'lockstep.yaml'
    config.write_text(yaml.safe_dump(LOCKSTEP))
    token, d = _decide(capsys, small_dataset, memory_file, '--config', str(config))
    assert d['scenario'] == token and d['scenario_type'] == 'waiting_for_pedestrian_to_cross'
    assert d['backend'] == 'llama_cpp' and d['fallback'] == '' and d['model'].endswith('.gguf')
    assert d['prompt_tokens'] > 300 and d['examples'] == 3 and d['rationale']
    assert d['candidate_id'] in 'ABCDE' and d['latency_ms'] > 0 and len(d['prompt_hash']) == 12
    _, vote = _decide(capsys, small_dataset, memory_file, '--backend', 'memory_vote')
    assert vote['backend'] == 'memory_vote' and vote['fallback'] == '' and vote['rationale'].startswith('memory:')


def test_decide_reads_a_real_memory_bank_with_its_own_encoder(capsys, small_dataset, tmp_path):
    from lilo_encoder.checkpoint import default_checkpoint_path
    from lilo_memory.operations import add_from_dataset, init_memory

    bank = init_memory(tmp_path / 'memory.db', default_checkpoint_path())
    add_from_dataset(bank, small_dataset, 'val14', simulate=False)
    bank.close()
    token, d = _decide(capsys, small_dataset, tmp_path / 'memory.db', '--backend', 'memory_vote')
    assert d['scenario'] == token and d['backend'] == 'memory_vote' and d['examples'] == 3
    assert d['prompt_tokens'] > 0 and d['rationale'].startswith('memory:')
    # the 14 stored scenes minus the query itself, nearest first
    assert len(d['neighbours']) == 3 and token not in [n['scenario_token'] for n in d['neighbours']]
    assert [n['distance'] for n in d['neighbours']] == sorted(n['distance'] for n in d['neighbours'])


def test_decide_names_a_bad_memory_file(capsys, small_dataset, tmp_path):
    bad = tmp_path / 'memory.json'
    bad.write_text('{"format": "something else"}')
    token = load_split(small_dataset, 'val14')[0].token
    rc = lilo_main(
        [
            'reasoner',
            'decide',
            '--memory',
            str(bad),
            '--data',
            str(small_dataset),
            '--split',
            'val14',
            '--scenario',
            token,
        ]
    )
    assert rc == 2 and f'{bad}: not a stand-in memory file' in capsys.readouterr().err


def test_standin_is_built_from_real_closed_loop_evaluations(small_dataset, tmp_path):
    from lilo_reasoner.scenes import SceneSource
    from lilo_reasoner.standin_memory import build_standin
    from lilo_sim_bridge.evaluation.results import scenario_path, to_percent

    source = SceneSource(small_dataset, 'val14')
    refs = [r for r in source.refs() if r.scenario_type == 'stopping_with_lead']
    memory = build_standin(source, ('cautious', 'default'), None, tmp_path / 'eval', workers=1, refs=refs)
    assert memory.presets == ('default', 'cautious') and len(memory.experiences) == 1
    e = memory.experiences[0]
    assert e.scenario_token == refs[0].token and e.embedding.shape == (64,)
    for p in memory.presets:
        result = json.loads(scenario_path(tmp_path / 'eval' / p, f'pdm_closed:{p}', e.scenario_token).read_text())
        assert e.scores[p] == to_percent(result['score'])
    memory.save(tmp_path / 'm.json')
    again = StandinMemory.load(tmp_path / 'm.json')
    assert again.experiences[0].scores == e.scores and again.experiences[0].description == e.description


def test_decide_refuses_bad_inputs_in_one_line(capsys, small_dataset, memory_file, tmp_path):
    import shutil

    token = load_split(small_dataset, 'val14')[0].token
    base = ['reasoner', 'decide', '--split', 'val14', '--backend', 'memory_vote']
    junk = tmp_path / 'random.bin'
    junk.write_bytes(bytes(range(256)) * 16)
    data = tmp_path / 'data'
    shutil.copytree(small_dataset, data)
    (data / 'splits' / 'val14' / 'lilo-val14-s0-junk-00000.db').write_bytes(bytes(range(256)) * 16)
    for argv, why in (
        (
            ['--memory', str(memory_file), '--data', str(small_dataset), '--scenario', token, '--iteration', '100000'],
            f'scenario {token}: iteration 100000 outside [-20, 150]',
        ),
        (['--memory', str(junk), '--data', str(small_dataset), '--scenario', token], f'{junk}: not a JSON stand-in'),
        (
            ['--memory', str(memory_file), '--data', str(data), '--scenario', 'ffffffffffffffff'],
            'no scenario with token ffffffffffffffff (unreadable logs: lilo-val14-s0-junk-00000.db)',
        ),
    ):
        assert lilo_main([*base, *argv]) == 2, argv
        err = capsys.readouterr().err
        assert err.startswith('lilo reasoner: error: ') and why in err and 'Traceback' not in err, err
    # a readable scenario of a split with an unreadable log still decides
    assert lilo_main([*base, '--memory', str(memory_file), '--data', str(data), '--scenario', token, '--json']) == 0
    assert json.loads(capsys.readouterr().out)['scenario'] == token
