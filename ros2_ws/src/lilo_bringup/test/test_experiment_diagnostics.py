"""decision_stats: what the experiment reports say about the chain, from recorded decision records."""

from __future__ import annotations

from lilo_bringup.experiments.diagnostics import decision_stats


def _result(token, score, behavior, cluster=-1, proven=None, types=('a', 'b'), fallback=''):
    decision = {
        'cluster_id': cluster,
        'proven_behavior': proven,
        'behavior': behavior,
        'fallback_reason': fallback,
        'neighbours': [{'scenario_type': t} for t in types],
        'latency_ms': {'retrieval': 1.0, 'reasoner': 9.0},
    }
    return {'token': token, 'status': 'ok', 'score': score, 'scenario_type': 'a', 'decisions': [decision]}


def test_decision_stats_measure_the_chain_and_the_gain_over_the_default_per_scenario():
    results = [
        _result('t1', 0.9, 'cautious@1', cluster=2, proven='cautious@1'),
        _result('t2', 0.5, 'default@0', cluster=2, proven='cautious@1', fallback='timeout'),
        _result('t3', 0.7, 'default@0', types=('a', 'a')),
    ]
    out = decision_stats(results, {'t1': 0.6, 't2': 0.5, 't3': 0.8})
    assert out['decisions'] == 3 and out['in_cluster'] == 2 / 3 and out['with_proven_behavior'] == 2 / 3
    assert out['followed_proven'] == 0.5 and out['fallback'] == 1 / 3 and out['non_default_choice'] == 1 / 3
    assert out['neighbour_type_accuracy'] == (0.5 + 0.5 + 1.0) / 3 and out['decision_ms_median'] == 10.0
    assert round(out['mean_gain_vs_default'], 6) == round((30.0 + 0.0 - 10.0) / 3, 6)
    assert (out['better_than_default'], out['worse_than_default']) == (1, 1)
    assert '(1 better, 1 worse of 3)' in out['summary']
    assert 'better' not in decision_stats(results)['summary']  # no baseline given: no gain claimed
