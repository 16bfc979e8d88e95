"""The rivals' arithmetic on hand-made scores: best fixed, best per type, oracle, headroom and regret."""

import numpy as np
import pytest

from lilo_common.errors import ConfigError
from lilo_memory.rivals import (
    best_fixed,
    best_per_type,
    headroom_share,
    oracle,
    paired_difference,
    regret,
    rival_table,
)

ORDER = ('default', 'slow', 'wide')
# two types; 'slow' wins type a, 'wide' wins type b, 'slow' has the best mean overall
SCORES = {
    'a1': {'default': 50.0, 'slow': 90.0, 'wide': 40.0},
    'a2': {'default': 60.0, 'slow': 80.0, 'wide': 95.0},
    'b1': {'default': 70.0, 'slow': 60.0, 'wide': 100.0},
    'b2': {'default': 100.0, 'slow': 70.0, 'wide': 60.0},
}
TYPES = {'a1': 'a', 'a2': 'a', 'b1': 'b', 'b2': 'b'}


def test_best_fixed_per_type_and_oracle():
    assert best_fixed(SCORES, ORDER) == 'slow'  # means: default 70, slow 75, wide 73.75
    assert best_fixed(SCORES, ORDER, ['a1', 'a2']) == 'slow'
    assert best_per_type(SCORES, TYPES, ORDER) == {'a': 'slow', 'b': 'default'}
    assert oracle(SCORES) == {'a1': 90.0, 'a2': 95.0, 'b1': 100.0, 'b2': 100.0}


def test_ties_keep_the_earlier_behavior_so_the_default_is_never_displaced_by_an_equal():
    scores = {'x': {'default': 80.0, 'slow': 80.0, 'wide': 70.0}}
    assert best_fixed(scores, ORDER) == 'default'
    assert best_fixed(scores, ('slow', 'default', 'wide')) == 'slow'


def test_the_table_in_hindsight():
    table = rival_table(SCORES, TYPES, ORDER)
    assert table.chosen_on == 'hindsight'
    assert table.fixed_behavior == 'slow'
    total = table.rows['total']
    assert (total.n, total.default, total.best_fixed, total.oracle) == (4, 70.0, 75.0, 96.25)
    assert total.best_per_type == pytest.approx((90 + 80 + 70 + 100) / 4)
    assert table.headroom == pytest.approx(21.25)
    a = table.rows['a']
    assert (a.default, a.best_fixed, a.best_per_type, a.oracle, a.per_type_behavior) == (55.0, 85.0, 85.0, 92.5, 'slow')
    # fine: the default passes (b2); fixed: only another behavior passes (a1, a2, b1); unfixed: none
    assert (total.fine, total.fixed, total.unfixed) == (1, 3, 0)


def test_behaviors_chosen_on_another_split_are_scored_here():
    table = rival_table(SCORES, TYPES, ORDER, fixed='wide', per_type={'a': 'wide'}, chosen_on='train')
    assert table.fixed_behavior == 'wide' and table.chosen_on == 'train'
    assert table.rows['total'].best_fixed == pytest.approx(73.75)
    assert table.per_type_behaviors == {'a': 'wide', 'b': 'wide'}  # b was not chosen there: best fixed
    assert table.rows['b'].best_per_type == pytest.approx(80.0)


def test_headroom_share_and_regret():
    assert headroom_share(80.0, 70.0, 90.0) == pytest.approx(0.5)
    assert headroom_share(60.0, 70.0, 90.0) == pytest.approx(-0.5)
    assert headroom_share(80.0, 90.0, 90.0) is None
    assert headroom_share(None, 70.0, 90.0) is None
    chosen = {'a1': 90.0, 'a2': 80.0, 'b1': 70.0}
    assert regret(chosen, SCORES, TYPES) == pytest.approx({'a': 7.5, 'b': 30.0, 'total': 15.0})


def test_gaps_are_named():
    with pytest.raises(ConfigError, match='a1 has no score for wide'):
        rival_table({'a1': {'default': 1.0, 'slow': 2.0}}, TYPES, ORDER)
    with pytest.raises(ConfigError, match='zz'):
        regret({'zz': 1.0}, SCORES, TYPES)
    with pytest.raises(ConfigError, match='not in the library'):
        rival_table(SCORES, TYPES, ORDER, fixed='other')


def test_the_paired_difference_is_the_mean_lead_on_shared_scenarios_with_a_seeded_bootstrap_interval():
    rng = np.random.default_rng(1)
    rival = {f't{i}': float(s) for i, s in enumerate(rng.uniform(40, 100, 200))}
    chosen = {t: s + (30.0 if i % 10 == 0 else 0.0) for i, (t, s) in enumerate(rival.items())}  # 20 scenes +30
    chosen['only-here'] = 0.0  # a scenario the rival did not drive is not compared
    diff = paired_difference(chosen, rival)
    assert diff['n'] == 200 and diff['changed'] == 20
    assert diff['mean'] == pytest.approx(3.0)
    # the interval holds the mean, excludes 0 here, and is about +-1.96 standard errors of the mean wide
    d = np.array([chosen[t] - rival[t] for t in rival])
    se = d.std(ddof=1) / np.sqrt(len(d))
    assert diff['low'] < 3.0 < diff['high'] and diff['low'] > 0.0
    assert diff['high'] - diff['low'] == pytest.approx(2 * 1.96 * se, rel=0.15)
    assert paired_difference(chosen, rival) == diff  # seeded: one result, one interval
    swapped = paired_difference(rival, chosen)
    assert swapped['mean'] == pytest.approx(-3.0)
    assert (swapped['low'], swapped['high']) == pytest.approx((-diff['high'], -diff['low']))
    same = paired_difference(rival, rival)
    assert (same['mean'], same['low'], same['high'], same['changed']) == (0.0, 0.0, 0.0, 0)
    with pytest.raises(ConfigError, match='no scenario'):
        paired_difference({'a': 1.0}, {'b': 1.0})
    with pytest.raises(ConfigError, match='level'):
        paired_difference(chosen, rival, level=1.5)


def test_a_split_resolved_to_its_oracles_gives_the_complete_table():
    from lilo_memory.rivals import check_resolved, needed_behaviors, oracle_behaviors

    # each scenario's scores up to its first at the ceiling, and best fixed ('slow') and its type's best:
    # b2's default is at the ceiling, so its 'wide' is not needed
    per_type = {'a': 'slow', 'b': 'default'}
    resolved = {t: dict(SCORES[t]) for t in ('a1', 'b1')} | {'b2': {'default': 100.0, 'slow': 70.0}}
    full = {t: SCORES[t] for t in resolved}
    table = rival_table(resolved, TYPES, ORDER, fixed='slow', per_type=per_type, chosen_on='train')
    complete = rival_table(full, TYPES, ORDER, fixed='slow', per_type=per_type, chosen_on='train')
    assert table.rows == complete.rows and table.means is None and complete.means is not None
    assert (
        oracle_behaviors(resolved, ORDER)
        == oracle_behaviors(full, ORDER)
        == {
            'a1': 'slow',
            'b1': 'wide',
            'b2': 'default',
        }
    )
    assert needed_behaviors({'default': 100.0}, ORDER) == []  # the default at the ceiling ends the search
    assert needed_behaviors({'slow': 100.0}, ORDER) == ['default']
    assert needed_behaviors({'default': 70.0}, ORDER) == ['slow', 'wide']
    with pytest.raises(ConfigError, match='b2 has no score for slow'):  # best fixed is required
        rival_table({'b2': {'default': 100.0}}, TYPES, ORDER, fixed='slow', per_type=per_type, chosen_on='train')
    with pytest.raises(ConfigError, match='a1 has no score for wide'):  # before any at the ceiling: a gap
        check_resolved({'a1': {'default': 50.0, 'slow': 90.0}}, ORDER, {})
    with pytest.raises(ConfigError, match='b2 has no score for wide'):  # in hindsight every behavior is needed
        rival_table(resolved, TYPES, ORDER)
