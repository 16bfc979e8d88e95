"""The evaluation runner and `lilo eval`: same numbers on 1 worker, 2 processes and Ray; resume; failures."""

import json

import pytest

from lilo_common.cli import main as lilo_main
from lilo_common.dataset import load_split, maps_root
from lilo_common.planning import AbstractPlanner
from lilo_sim_bridge import planner_registry
from lilo_sim_bridge.evaluation import evaluate


def scores(summary):
    return summary['final_score'], summary['per_type'], {t: s['score'] for t, s in summary['scenarios'].items()}


def test_cli_eval_writes_summary_report_and_resumes(sim_dataset, tmp_path, capsys):
    out = tmp_path / 'out'
    rc = lilo_main(
        [
            'eval',
            '--planner',
            'log_replay',
            '--data',
            str(sim_dataset),
            '--split',
            'mini',
            '--workers',
            '1',
            '--out',
            str(out),
        ]
    )
    assert rc == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['num_scenarios'] == 3 and summary['failed'] == {}
    assert 95.0 < summary['final_score'] <= 100.0
    assert set(summary['per_type']) == {'following_lane_with_lead', 'stationary_in_traffic'}
    one = next(iter(summary['scenarios'].values()))
    assert set(one['metrics']) >= {'no_ego_at_fault_collisions', 'time_to_collision_within_bound'}
    assert len(list((out / 'scenarios' / 'log_replay').glob('*.json'))) == 3
    report = (out / 'report.md').read_text()
    assert '| following_lane_with_lead | 2 |' in report and (out / 'figures' / 'per_type.png').is_file()
    assert len(list((out / 'figures').glob('worst_*.png'))) == 3
    # --resume with every scenario finished recomputes nothing and gives the same summary.
    stamp = {p.name: p.stat().st_mtime_ns for p in (out / 'scenarios' / 'log_replay').glob('*.json')}
    assert (
        lilo_main(
            [
                'eval',
                '--planner',
                'log_replay',
                '--data',
                str(sim_dataset),
                '--split',
                'mini',
                '--workers',
                '1',
                '--resume',
                '--out',
                str(out),
            ]
        )
        == 0
    )
    assert {p.name: p.stat().st_mtime_ns for p in (out / 'scenarios' / 'log_replay').glob('*.json')} == stamp
    assert scores(json.loads((out / 'summary.json').read_text())) == scores(summary)


def test_cli_errors_exit_2_without_traceback(sim_dataset, tmp_path, capsys):
    assert (
        lilo_main(['eval', '--planner', 'nope', '--data', str(sim_dataset), '--split', 'mini', '--out', str(tmp_path)])
        == 2
    )
    assert 'unknown planner' in capsys.readouterr().err
    assert (
        lilo_main(['eval', '--planner', 'idm', '--data', str(sim_dataset), '--split', 'val99', '--out', str(tmp_path)])
        == 2
    )


def test_two_workers_match_one(sim_dataset, tmp_path):
    refs = load_split(sim_dataset, 'mini', per_type=1)
    roots = maps_root(sim_dataset)
    one = evaluate('log_replay', refs, roots, workers=1, out=tmp_path / 'a', progress=False)
    two = evaluate('log_replay', refs, roots, workers=2, out=tmp_path / 'b', progress=False)
    assert scores(one) == scores(two)
    assert one['final_score'] is not None


def test_ray_matches_one_worker(sim_dataset, tmp_path):
    ray = pytest.importorskip('ray')
    refs = load_split(sim_dataset, 'mini', types=['stationary_in_traffic'])
    roots = maps_root(sim_dataset)
    one = evaluate('log_replay', refs, roots, workers=1, progress=False)
    try:
        on_ray = evaluate('log_replay', refs, roots, use_ray=True, progress=False)
    except Exception as exc:  # pragma: no cover - depends on the machine
        pytest.skip(f'Ray cannot start here: {exc}')
    assert not ray.is_initialized()
    assert scores(one) == scores(on_ray)


class Raising(AbstractPlanner):
    name = 'raising'

    def initialize(self, initialization):
        pass

    def compute_trajectory(self, planner_input):
        raise ValueError('no plan')


def test_failed_scenarios_are_reported_and_the_run_goes_on(sim_dataset, tmp_path, monkeypatch):
    monkeypatch.setitem(planner_registry.PLANNERS, 'raising', lambda scenario: Raising())
    refs = load_split(sim_dataset, 'mini')
    s = evaluate('raising', refs, maps_root(sim_dataset), workers=1, out=tmp_path, progress=False)
    assert s['num_scenarios'] == 0 and s['final_score'] is None and len(s['failed']) == 3
    assert all('iteration 0: planner raising: ValueError: no plan' in why for why in s['failed'].values())
