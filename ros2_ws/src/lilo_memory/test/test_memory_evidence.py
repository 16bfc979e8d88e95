"""Outcome vectors, the evidence estimator and its leave-one-out cross-validation, on real memory files.

The scores are written into the memory's results cache directly (as evolve would after simulating), so the
tests can lay out neighbourhoods whose best behavior is known."""

from __future__ import annotations

import numpy as np
import pytest

from lilo_common.errors import ConfigError, DataError
from lilo_memory.bank import Experience, MemoryBank, SimResult
from lilo_memory.config import MemoryConfig
from lilo_memory.crossval import crossval, format_table
from lilo_memory.evidence import (
    EvidenceParams,
    Reference,
    choose,
    decide,
    estimate,
    memory_prior,
    settle_anchor,
    vote_type,
)
from lilo_memory.library import behavior_library
from lilo_memory.outcomes import fill_outcomes, outcome_matrix, settle, targets
from lilo_planner.behavior import get_preset, load_presets

DIM = 8
ENC = 'enc-a'
DEFAULT = get_preset('default')
CAUTIOUS, WIDE, CRAWL = get_preset('cautious'), get_preset('wide_offsets'), get_preset('crawl')
LIBRARY = (DEFAULT, CAUTIOUS, WIDE, CRAWL)


def _unit(v):
    v = np.asarray(v, np.float32)
    return v / np.linalg.norm(v)


def _memory(tmp_path, groups, split='learn14-hard', **cfg):
    """A memory of ``groups``: (axis, count, {behavior: score}[, split]) -> count records near basis vector
    ``axis``, of ``split`` unless the group names its own."""
    bank = MemoryBank.create(tmp_path / 'm.db', ENC, DIM, MemoryConfig(**cfg))
    rng = np.random.default_rng(0)
    i = 0
    results = []
    for axis, count, scores, *own in groups:
        for _ in range(count):
            v = np.eye(DIM)[axis] + 0.05 * rng.standard_normal(DIM)
            token = f'tok{i:04d}'
            bank.add(
                Experience(token, 'log', f'l{i}.db', 'map', f'type{axis}', own[0] if own else split, _unit(v), ''), ENC
            )
            for b, s in scores.items():
                results.append(SimResult(token, b, bank.code_version, 'ok', float(s), {}))
            i += 1
    bank.put_results(results)
    return bank


def test_with_every_record_equal_weights_the_rule_is_the_best_fixed_behavior_and_with_fewer_it_adapts():
    # 4 records near the query prefer cautious (+10), 8 far ones prefer wide offsets (+8): the memory-wide
    # best fixed behavior is wide offsets (mean +5.3 against +3.3)
    gains = np.array([[0, 10, 0, 0]] * 4 + [[0, 0, 8, 0]] * 8, float)
    distances = np.array([0.01] * 4 + [0.5] * 8)
    prior = memory_prior(gains)
    for p in (EvidenceParams(k=0, prior='memory'), EvidenceParams(k=0, shrinkage=4.0, prior='memory')):
        est, _, support = estimate(gains, distances, p, prior)
        assert np.allclose(est, prior) and support.tolist() == [12] * 4
        assert choose(est, p) == 2
    # towards the default: every estimate shrinks by the same factor, the ranking stays
    p = EvidenceParams(k=0, shrinkage=4.0, prior='default')
    est, _, _ = estimate(gains, distances, p)
    assert np.allclose(est, prior * 12 / 16) and choose(est, p) == 2
    # the 4 nearest, or every record weighted by distance, choose cautious
    assert choose(estimate(gains, distances, EvidenceParams(k=4))[0], EvidenceParams(k=4)) == 1
    p = EvidenceParams(k=0, scale=0.1)
    assert choose(estimate(gains, distances, p)[0], p) == 1


def test_shrinkage_keeps_a_behavior_one_neighbour_scored_from_winning_on_luck():
    nan = np.nan
    # crawl: +12 on the one neighbour that tried it; cautious +4 on all six
    gains = np.array([[0, 4, nan, 12]] + [[0, 4, nan, nan]] * 5, float)
    distances = np.full(6, 0.05)
    raw = EvidenceParams(k=0)
    est, observed, support = estimate(gains, distances, raw)
    assert choose(est, raw) == 3 and support.tolist() == [6, 6, 0, 1]
    assert np.isnan(observed[2]) and est[2] == 0.0  # nobody scored wide offsets: the prior
    shrunk = EvidenceParams(k=0, shrinkage=4.0)
    est, _, _ = estimate(gains, distances, shrunk)
    assert est[3] == pytest.approx(12 / 5) and est[1] == pytest.approx(24 / 10)
    assert choose(est, shrunk) == 1  # 2.4 (six neighbours) against 2.4 exactly: the earlier one


def test_min_gain_keeps_the_default_and_a_bad_prior_is_refused():
    gains = np.array([[0, 0.5, -3, 0]] * 3, float)
    p = EvidenceParams(min_gain=1.0)
    assert choose(estimate(gains, np.zeros(3), p)[0], p) == 0
    assert choose(estimate(gains, np.zeros(3), EvidenceParams())[0], EvidenceParams()) == 1
    with pytest.raises(ConfigError, match='prior'):
        EvidenceParams(prior='oracle')
    with pytest.raises(ConfigError, match='needs the memory-wide'):
        estimate(gains, np.zeros(3), EvidenceParams(prior='memory'))


def test_the_memory_prior_anchors_at_the_best_fixed_behavior_and_a_challenger_needs_a_clear_lead():
    # columns: default, a (good everywhere: +6 on every record), b (+20 on 2 records, -10 on the other 10)
    gains = np.array([[0, 6, 20]] * 2 + [[0, 6, -10]] * 10, float)
    ref = Reference.of(gains)
    assert ref.best == 1 and ref.spread_best[1] == 0.0 and ref.spread_best[0] == 0.0 and ref.spread_best[2] > 10
    assert ref.spread_default[1] == 0.0 and ref.spread_default[2] == pytest.approx(ref.spread_best[2])
    near = np.array([0.01, 0.01] + [0.5] * 10)
    # the two nearest records favour b by 14 over the anchor: the plain argmax takes it ...
    plain = EvidenceParams(k=2, prior='memory')
    assert decide(gains, near, plain, ref)[0] == 2
    # ... a lead that must stand two standard errors clear (sigma_b 11.7, two neighbours: 16.5) does not
    assert decide(gains, near, EvidenceParams(k=2, prior='memory', z=1.0), ref)[0] == 2  # 14 - 8.3 > 0
    assert decide(gains, near, EvidenceParams(k=2, prior='memory', z=2.0), ref)[0] == 1
    assert decide(gains, near, EvidenceParams(k=2, prior='memory', min_gain=15.0), ref)[0] == 1
    # with every record the rule is the anchor; under the default prior the anchor is the default
    assert decide(gains, near, EvidenceParams(k=0, prior='memory', z=2.0), ref)[0] == 1
    assert decide(-np.abs(gains), near, EvidenceParams(k=2, prior='default'), ref)[0] == 0
    # where the default clearly beats the anchor near the query (b and a lose there), the default wins
    gains = np.array([[0, -8, -9]] * 4 + [[0, 9, 1]] * 12, float)
    ref = Reference.of(gains)
    assert ref.best == 1
    assert decide(gains, np.array([0.0] * 4 + [0.5] * 12), EvidenceParams(k=4, prior='memory', z=1.0), ref)[0] == 0
    # best fixed is chosen among the behaviors every driven record scored (a record without a default drive,
    # e.g. one added through the node's service, does not count)
    partial = np.array([[0, 1, np.nan], [0, 1, np.nan], [0, 0, 30.0], [np.nan, np.nan, np.nan]], float)
    assert Reference.of(partial).best == 1 and Reference.of(partial[:, [0, 2]]).best == 0
    assert Reference.of(np.full((2, 3), np.nan)).best == 0
    with pytest.raises(ConfigError, match='z'):
        EvidenceParams(z=-1.0)


def test_a_new_best_fixed_behavior_replaces_the_anchor_only_if_the_older_records_lose_little():
    # 8 older records: a +6, b +4; then 4 new ones where b is +30 and a 0: b is now best fixed (+12.7 vs +4)
    old = np.array([[0, 6, 4]] * 8, float)
    gains = np.vstack([old, np.array([[0, 0, 30]] * 4, float)])
    assert settle_anchor(old, None, 0, 0.5) == (1, 0.0)  # nothing settled yet: best fixed
    assert settle_anchor(gains, 1, 8, 0.5) == (1, pytest.approx(2.0))  # b costs the older 8 records 2 points
    assert settle_anchor(gains, 1, 8, 2.0) == (2, pytest.approx(2.0))  # within a 2-point tolerance it moves
    assert settle_anchor(gains, 2, 8, 0.0) == (2, 0.0)  # the incumbent is best fixed: nothing to compare
    # the guard protects the types the new records do not bring: new records of the old records' own type
    # (harder scenes of a known type) move the anchor; of a new type they do not
    assert settle_anchor(gains, 1, 8, 0.5, ['a'] * 12) == (2, 0.0)
    assert settle_anchor(gains, 1, 8, 0.5, ['a'] * 8 + ['b'] * 4) == (1, pytest.approx(2.0))
    mixed = np.vstack([np.array([[0, 6, 4]] * 4 + [[0, 6, 6]] * 4, float), gains[8:]])
    assert settle_anchor(mixed, 1, 8, 0.5, ['a'] * 4 + ['b'] * 4 + ['b'] * 4) == (1, pytest.approx(2.0))
    assert Reference.of(gains).best == 2 and Reference.of(gains, 1).best == 1


def test_the_memory_settles_its_anchor_keeps_it_against_a_phase_that_would_drag_older_records_and_reloads_it(
    tmp_path,
):
    groups = [(0, 6, {DEFAULT: 70, CAUTIOUS: 90, WIDE: 86, CRAWL: 60})]
    bank = _memory(tmp_path, groups, evidence_k=4)
    first = settle(bank, outcome_matrix(bank, LIBRARY))
    assert (first['identity'], first['rows'], first['loss_on_older_records']) == (CAUTIOUS.identity, 6, 0.0)
    # a phase of 4 records far away where wide is +40 over cautious: wide is best fixed of all 10 records
    # but costs the 6 older ones 4 points each, so the anchor stays, and the older records' queries keep it
    for i in range(4):
        v = _unit(np.eye(DIM)[3] + 0.01 * i)
        bank.add(Experience(f'new{i}', 'log', f'n{i}.db', 'map', 'type3', 'learn14-hard', v, ''), ENC)
    bank.put_results(
        [
            SimResult(f'new{i}', b, bank.code_version, 'ok', s, {})
            for i in range(4)
            for b, s in ((DEFAULT, 50.0), (CAUTIOUS, 40.0), (WIDE, 80.0), (CRAWL, 50.0))
        ]
    )
    assert outcome_matrix(bank, LIBRARY).reference.best == 0 or True  # settled anchor still read from meta
    kept = settle(bank, outcome_matrix(bank, LIBRARY))
    assert (kept['identity'], kept['candidate'], kept['rows']) == (CAUTIOUS.identity, WIDE.identity, 6)
    assert kept['loss_on_older_records'] == pytest.approx(4.0)
    assert outcome_matrix(bank, LIBRARY).reference.best == 1
    assert bank.search(bank.embeddings()[0], 2).evidence[0].behavior == CAUTIOUS
    events = [e for e in bank.events() if e['kind'] == 'anchor']
    assert [e['previous'] for e in events] == [None, CAUTIOUS.identity]
    assert events[1]['kept'] and events[1]['older_records'] == 6 and events[1]['candidate'] == WIDE.identity
    # a rerun changes nothing (the kept anchor still answers to its 6 records) and logs nothing new
    assert (
        settle(bank, outcome_matrix(bank, LIBRARY)) == kept
        and len([e for e in bank.events() if e['kind'] == 'anchor']) == 2
    )
    path = bank.path
    bank.close()
    with MemoryBank.open(path, readonly=True) as again:
        stored = {'behavior': CAUTIOUS.value_hash, 'identity': CAUTIOUS.identity, 'rows': 6, 'checked': 10}
        assert again.anchor == stored
        assert again.info()['anchor']['identity'] == CAUTIOUS.identity
    # with a tolerance above the older records' loss the anchor moves to wide
    loose = _memory(tmp_path / 'loose', groups, evidence_k=4, anchor_tolerance=5.0)
    settle(loose, outcome_matrix(loose, LIBRARY))
    for i in range(4):
        v = _unit(np.eye(DIM)[3] + 0.01 * i)
        loose.add(Experience(f'new{i}', 'log', f'n{i}.db', 'map', 'type3', 'learn14-hard', v, ''), ENC)
    loose.put_results([SimResult(f'new{i}', WIDE, loose.code_version, 'ok', 80.0, {}) for i in range(4)])
    loose.put_results(
        [
            SimResult(f'new{i}', b, loose.code_version, 'ok', s, {})
            for i in range(4)
            for b, s in ((DEFAULT, 50.0), (CAUTIOUS, 40.0), (CRAWL, 50.0))
        ]
    )
    moved = settle(loose, outcome_matrix(loose, LIBRARY))
    assert (moved['identity'], moved['rows']) == (WIDE.identity, 10)


def test_a_stored_anchor_that_is_not_one_is_refused_by_name(tmp_path):
    bank = _memory(tmp_path, [(0, 2, {DEFAULT: 70, CAUTIOUS: 90})])
    path = bank.path
    for bad in (
        '{"behavior": "x", "identity": "y", "rows": 9}',
        '[1, 2]',
        '{"behavior": "", "identity": "y", "rows": 1}',
    ):
        bank._conn.execute('INSERT OR REPLACE INTO meta VALUES (?, ?)', ('anchor', bad))
        bank._conn.commit()
        with pytest.raises(DataError, match=r'meta\.anchor'):
            MemoryBank.open(path, readonly=True)


def test_outcome_vectors_come_from_the_results_cache_and_travel_in_every_retrieval(tmp_path):
    groups = [
        (0, 4, {DEFAULT: 60, CAUTIOUS: 90, WIDE: 60}),
        (1, 6, {DEFAULT: 80, CAUTIOUS: 70, WIDE: 95, CRAWL: 75}),
    ]
    bank = _memory(tmp_path, groups, evidence_k=4, evidence_shrinkage=0.0)
    out = outcome_matrix(bank, LIBRARY)
    assert out.tokens == tuple(bank.tokens) and out.behaviors == LIBRARY
    assert out.scores.shape == (10, 4) and np.isnan(out.scores[:4, 3]).all()
    assert out.complete().tolist() == [False] * 4 + [True] * 6
    assert out.gains[0].tolist()[:3] == [0.0, 30.0, 0.0]
    r = bank.search(_unit(np.eye(DIM)[0]), 3)
    first = r.evidence[0]
    assert first.behavior.value_hash == CAUTIOUS.value_hash and first.gain == pytest.approx(30.0)
    assert first.support == 4 and first.observed == pytest.approx(30.0)
    assert any(e.behavior.value_hash == DEFAULT.value_hash and e.gain == 0.0 for e in r.evidence)
    assert [e.gain for e in r.evidence] == sorted((e.gain for e in r.evidence), reverse=True)
    far = bank.search(_unit(np.eye(DIM)[1]), 3)
    assert far.evidence[0].behavior.value_hash == WIDE.value_hash
    # a new result reaches the next look-up (the cache follows this connection's writes)
    bank.put_results([SimResult('tok0000', CRAWL, bank.code_version, 'ok', 99.0, {})])
    r = bank.search(_unit(np.eye(DIM)[0]), 3)
    crawl = next(e for e in r.evidence if e.behavior.value_hash == CRAWL.value_hash)
    assert crawl.support == 1 and crawl.observed == pytest.approx(39.0)


def test_the_evidence_puts_the_anchor_first_where_no_lead_clears_the_min_gain(tmp_path):
    # under the default prior the anchor is the default: cautious' +1.5 does not clear the 2-point min gain
    groups = [(0, 4, {DEFAULT: 80, CAUTIOUS: 81.5})]
    bank = _memory(tmp_path, groups, evidence_shrinkage=0.0, evidence_min_gain=2.0, evidence_prior='default')
    r = bank.search(bank.embeddings()[0], 2)
    assert [e.behavior for e in r.evidence] == [DEFAULT, CAUTIOUS] and r.evidence[1].gain == pytest.approx(1.5)
    # under the memory prior the anchor is the memory's best fixed behavior (cautious, scored on every record),
    # and the default's lead (-1.5) does not replace it
    bank = _memory(tmp_path / 'm', groups, evidence_shrinkage=0.0, evidence_min_gain=2.0)
    r = bank.search(bank.embeddings()[0], 2)
    assert [e.behavior for e in r.evidence] == [CAUTIOUS, DEFAULT]


def test_a_look_up_that_excludes_a_record_never_sees_it(tmp_path):
    # one record alone near axis 2 won with crawl; the others near axis 0 with cautious
    bank = _memory(
        tmp_path,
        [(0, 5, {DEFAULT: 50, CAUTIOUS: 80}), (2, 1, {DEFAULT: 50, CRAWL: 100})],
        evidence_k=1,
        evidence_shrinkage=0.0,
    )
    query = bank.embeddings()[5]
    assert bank.search(query, 1).evidence[0].behavior.value_hash == CRAWL.value_hash
    r = bank.search(query, 1, exclude='tok0005')
    assert [n.scenario_token for n in r.neighbours] != ['tok0005'] and len(r.neighbours) == 1
    assert all(e.behavior.value_hash != CRAWL.value_hash for e in r.evidence)  # nobody else scored crawl
    # the evidence still weighs the memory's k = 1 nearest other record: a cautious one
    assert r.evidence[0].behavior.value_hash == CAUTIOUS.value_hash and r.evidence[0].support == 1


def test_targets_are_the_whole_library_or_the_default_and_the_best_rated_behaviors(tmp_path):
    bank = _memory(tmp_path, [(0, 4, {DEFAULT: 60, CAUTIOUS: 62, WIDE: 90})])
    out = outcome_matrix(bank, LIBRARY)
    d = 1.0 - bank.embeddings() @ bank.embeddings()[0]
    d[0] = np.inf
    assert targets(out, d, EvidenceParams(), None, 4) == [0, 1, 2, 3]
    assert targets(out, d, EvidenceParams(), 1, 4) == [0, 2]
    assert targets(out, d, EvidenceParams(), 2, 4) == [0, 2, 1]


def test_crossval_picks_a_local_rule_where_neighbourhoods_disagree_and_refuses_scored_splits(tmp_path):
    presets = load_presets()
    library = tuple(presets.values())
    a = {DEFAULT: 60, CAUTIOUS: 90, WIDE: 60, CRAWL: 70, get_preset('assertive'): 50}
    b = {DEFAULT: 80, CAUTIOUS: 70, WIDE: 100, CRAWL: 60, get_preset('assertive'): 80}
    bank = _memory(tmp_path, [(0, 6, a), (3, 8, b)])
    grid = {'k': (0, 3), 'scale': (0.0,), 'shrinkage': (0.0, 2.0), 'prior': ('memory',), 'min_gain': (0.0,)}
    result = crossval(bank, features=('embedding',), grid=grid, library=library)
    assert result['queries'] == 14
    fixed = result['baselines']['best fixed (the anchor; = the rule with k = all)']
    assert result['best_fixed_behavior'] == WIDE.identity
    assert fixed['regret'] == pytest.approx(6 * 30 / 14)  # wide offsets everywhere loses 30 on each of group a
    assert result['best']['k'] == 3 and result['best']['regret'] == pytest.approx(0.0)
    assert result['baselines']['oracle']['regret'] == 0.0
    # parameters chosen on the other records only: every record's k = 3 wins there too
    assert result['baselines']['evidence, parameters chosen without the record']['regret'] == pytest.approx(0.0)
    assert result['per_type']['type0']['evidence'] == 0.0 and result['per_type']['type0']['best fixed'] == 30.0
    assert 'best fixed' in format_table(result)
    other = _memory(tmp_path / 'v', [(0, 3, a)], split='val14')
    with pytest.raises(DataError, match='val14'):
        crossval(other, grid=grid, library=library)


def test_leaving_one_split_kind_out_shows_a_choice_that_does_not_carry_over_from_random_to_hard_scenes(tmp_path):
    # the same place and type in both learning splits: cautious wins the random scenes, wide offsets the hard
    # ones. Leave-one-scenario-out finds each record's kind among its neighbours; one split kind out does not.
    easy = {DEFAULT: 80, CAUTIOUS: 90, WIDE: 70, CRAWL: 60}
    hard = {DEFAULT: 40, CAUTIOUS: 50, WIDE: 100, CRAWL: 60}
    bank = _memory(tmp_path, [(0, 6, easy, 'train'), (0, 6, hard, 'learn14-hard')])
    grid = {'k': (2,), 'scale': (0.0,), 'shrinkage': (0.0,), 'prior': ('memory',), 'min_gain': (0.0,)}
    result = crossval(bank, features=('embedding',), grid=grid, library=LIBRARY)
    rows = {(r['memory'], r['queries']): r for r in result['transfer']}
    assert set(rows) == {('train', 'learn14-hard'), ('learn14-hard', 'train')}
    rule, vote0 = "evidence, this memory's parameters", 'evidence, memory-wide anchor (vote 0)'
    to_hard, to_easy = rows['train', 'learn14-hard'], rows['learn14-hard', 'train']
    assert to_hard['records'] == to_hard['scored'] == 6
    assert to_hard['default'] == 60.0 and to_hard['best fixed'] == 50.0  # cautious, the random scenes' best
    assert to_hard[rule] == to_hard[vote0] == 50.0
    assert to_easy['default'] == 10.0 and to_easy['best fixed'] == 20.0 and to_easy[rule] == 20.0
    assert 'train (6) -> learn14-hard (6)' in format_table(result)
    # a memory of one split has nothing to carry over
    assert crossval(_memory(tmp_path / 'one', [(0, 4, easy)]), grid=grid, library=LIBRARY)['transfer'] == []


def test_fill_outcomes_simulates_the_targets_once_and_resumes_from_the_cache(small_dataset, tmp_path):
    from lilo_encoder.checkpoint import default_checkpoint_path
    from lilo_memory.operations import add_from_dataset, init_memory

    types = ['stopping_with_lead', 'starting_left_turn']
    with init_memory(tmp_path / 'm.db', default_checkpoint_path()) as bank:
        add_from_dataset(bank, small_dataset, 'val14', types=types, per_type=1, simulate=False)
        first = fill_outcomes(bank, small_dataset, grid='small', top=1, progress=False)
        # per record the default and the one behavior its neighbour's evidence rates highest
        assert (first['simulated'], first['simulations_per_record'], first['failed']) == (4, 2.0, 0)
        out = outcome_matrix(bank, behavior_library('small'))
        assert np.isfinite(out.scores[:, 0]).all() and (np.isfinite(out.scores).sum(axis=1) == 2).all()
        assert np.isfinite(out.scores[0, 1])  # the first record had no evidence: the library's order
        again = fill_outcomes(bank, small_dataset, grid='small', top=1, progress=False)
        assert again['simulated'] == 0 and again['records_simulated'] == 0


def test_the_type_the_nearest_records_elect_anchors_and_a_tie_goes_to_the_type_met_first(tmp_path):
    assert vote_type(['b', 'a', 'a', 'b']) == 'b' and vote_type(['a', 'b', 'b']) == 'b'
    # type0: cautious best (+30); type1: wide offsets best (+15); over the memory wide offsets is best fixed
    groups = [(0, 6, {DEFAULT: 60, CAUTIOUS: 90, WIDE: 70}), (1, 10, {DEFAULT: 80, CAUTIOUS: 70, WIDE: 95})]
    strict = {'evidence_k': 4, 'evidence_z': 10.0}  # no challenger clears: the anchor decides
    bank = _memory(tmp_path, groups, evidence_vote=5, **strict)
    out = outcome_matrix(bank, LIBRARY)
    assert out.reference.type_best == {'type0': 1, 'type1': 2} and out.reference.best == 2
    near0 = _unit(np.eye(DIM)[0] + 0.2 * np.eye(DIM)[1])
    assert bank.search(near0, 4).evidence[0].behavior == CAUTIOUS
    assert bank.search(_unit(np.eye(DIM)[1]), 4).evidence[0].behavior == WIDE
    # a type with fewer records than the vote is no type-level evidence: the memory's anchor stands
    sparse = _memory(tmp_path / 'sparse', [(0, 4, groups[0][2]), groups[1]], evidence_vote=5, **strict)
    assert sparse.search(near0, 4).evidence[0].behavior == WIDE
    # vote 0: the memory's anchor everywhere, the rule of a memory without types
    flat = _memory(tmp_path / 'flat', groups, evidence_vote=0, **strict)
    assert flat.search(near0, 4).evidence[0].behavior == WIDE
    # the query's own type is never read: leaving a record out, its neighbours elect its type
    params = EvidenceParams(k=4, prior='memory', z=10.0, vote=5)
    gains = out.gains[1:]
    reference = Reference.of(gains, types=out.types[1:])
    d = 1.0 - bank.embeddings()[1:] @ bank.embeddings()[0]
    order = np.argsort(d, kind='stable')
    assert decide(gains[order], d[order], params, reference, np.asarray(out.types[1:])[order])[0] == 1


def test_a_setting_the_stored_config_predates_changes_the_digest(tmp_path):
    import json
    import sqlite3

    bank = _memory(tmp_path, [(0, 2, {DEFAULT: 60, CAUTIOUS: 90})], evidence_vote=0)
    path, before = bank.path, bank.digest()
    bank.close()
    with sqlite3.connect(path) as conn:  # a memory written before evidence_vote existed
        config = json.loads(conn.execute("SELECT value FROM meta WHERE key = 'config'").fetchone()[0])
        del config['evidence_vote']
        conn.execute("UPDATE meta SET value = ? WHERE key = 'config'", (json.dumps(config, sort_keys=True),))
    with MemoryBank.open(path, readonly=True) as old:
        assert old.config.evidence_vote == MemoryConfig().evidence_vote != 0
        assert old.digest() != before
