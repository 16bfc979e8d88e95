"""The strongest rivals of an adaptive planner, from every library behavior's score on every scenario.

A gain counts only against the best a non-adaptive planner can do (issue 23). Given the CLS-NR (0-100) of
each behavior of the shared library (:func:`lilo_memory.library.behavior_library`) on each scenario, this
module holds the arithmetic of the rivals' table, kept free of ROS and of simulation so that it is tested
on plain numbers:

- **default**: the library's first behavior (PDM-Closed's upstream config);
- **best fixed**: the one behavior with the best mean over a set of scenarios. Chosen on the learning
  splits (``train`` + ``learn14-hard``) and scored on a held-out one, it is a planner; chosen on the scored
  split itself, it is hindsight;
- **best per type**: one behavior per scenario type, chosen the same way;
- **oracle**: the best behavior of each scenario in hindsight, the ceiling of any chooser among the
  library's behaviors, not a planner;
- **headroom share**: how much of the oracle's gain over best fixed a chooser captures, and its **regret**
  (oracle − chosen) per type;
- **paired difference**: a chooser's mean lead over a rival on the same scenarios with a bootstrap interval,
  so that a gain of a few points, which a handful of crashes or passes make, is read with its uncertainty.

Ties go to the earlier behavior in library order (the default first), as the grid search breaks them, so
a behavior that only equals the default never displaces it. A failed simulation scores 0, as it does in
the memory's grid search.

**Resolved to the oracle.** Nothing scores above :data:`CEILING`, so a scenario's oracle and its oracle
behavior are known once the behaviors are scored in library order up to the first that reaches the ceiling
(all of them where none does): the later ones cannot beat it, nor tie it and come first. A table of
behaviors chosen elsewhere (best fixed, best per type) needs only those scenarios' scores plus the chosen
behaviors' (:func:`needed_behaviors`, :func:`check_resolved`); on the scored splits most scenarios have a
behavior at the ceiling early in the order, so most of the library need not be driven there.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from lilo_common.errors import ConfigError

#: a scenario counts as passed at this CLS-NR (0-100): *fine* when the default passes, *fixed* when only
#: another behavior does, *unfixed* when none does
PASS = 90.0

#: the highest CLS-NR (0-100) a drive can score
CEILING = 100.0

Scores = Mapping[str, Mapping[str, float]]  # token -> behavior identity -> CLS-NR (0-100)


def check_complete(scores: Scores, order: Sequence[str], source: str = 'library scores') -> None:
    """Every scenario must hold a score for every behavior of ``order``; the first gap is named."""
    for token, per in scores.items():
        missing = [b for b in order if b not in per]
        if missing:
            raise ConfigError(f'{source}: scenario {token} has no score for {missing[0]} ({len(missing)} missing)')


def is_complete(scores: Scores, order: Sequence[str]) -> bool:
    return all(b in per for per in scores.values() for b in order)


def needed_behaviors(known: Mapping[str, float], order: Sequence[str]) -> list[str]:
    """The behaviors of ``order`` still to score for a scenario's oracle, given its ``known`` scores: those
    before the first known one at the :data:`CEILING`, in library order (all the unknown ones if none is).
    Scored in that order, the first to reach the ceiling ends the search (module doc)."""
    out = []
    for b in order:
        if b in known:
            if known[b] >= CEILING:
                break
        else:
            out.append(b)
    return out


def check_resolved(
    scores: Scores, order: Sequence[str], required: Mapping[str, Sequence[str]], source: str = 'library scores'
) -> None:
    """Every scenario must hold its scores in library order up to its first at the ceiling (all of them where
    none is), and a score for each of its ``required`` behaviors (token -> identities); the first gap is named."""
    for token, per in scores.items():
        gap = next(iter(needed_behaviors(per, order)), None)
        if gap is None:
            gap = next((b for b in required.get(token, ()) if b not in per), None)
        if gap is not None:
            raise ConfigError(f'{source}: scenario {token} has no score for {gap}')


def rival_behaviors(types: Mapping[str, str], fixed: str, per_type: Mapping[str, str]) -> dict[str, tuple[str, str]]:
    """{token: (best fixed, its type's best per type)}: the behaviors the table scores on each scenario of a
    split beside its oracle (a type the choice lacks falls back to best fixed)."""
    return {t: (fixed, per_type.get(kind, fixed)) for t, kind in types.items()}


def means(scores: Scores, order: Sequence[str], tokens=None) -> dict[str, float]:
    """Mean score of each behavior over ``tokens`` (default: every scenario)."""
    tokens = sorted(scores) if tokens is None else list(tokens)
    if not tokens:
        raise ConfigError('no scenarios to average')
    return {b: float(np.mean([scores[t][b] for t in tokens])) for b in order}


def _argmax(values: Mapping[str, float], order: Sequence[str]) -> str:
    """The first behavior of ``order`` with the highest value; behaviors without a value are passed over (a
    scenario resolved to its oracle, module doc)."""
    present = [b for b in order if b in values]
    best = present[0]
    for b in present[1:]:
        if values[b] > values[best]:
            best = b
    return best


def best_fixed(scores: Scores, order: Sequence[str], tokens=None) -> str:
    """The behavior with the best mean over ``tokens`` (ties: the earlier in ``order``)."""
    return _argmax(means(scores, order, tokens), order)


def best_per_type(scores: Scores, types: Mapping[str, str], order: Sequence[str]) -> dict[str, str]:
    """For each scenario type, the behavior with the best mean over that type's scenarios."""
    by_type: dict[str, list[str]] = {}
    for token in sorted(scores):
        by_type.setdefault(types[token], []).append(token)
    return {t: best_fixed(scores, order, tokens) for t, tokens in sorted(by_type.items())}


def oracle(scores: Scores) -> dict[str, float]:
    """Each scenario's best score over the library (hindsight)."""
    return {t: max(per.values()) for t, per in scores.items()}


def oracle_behaviors(scores: Scores, order: Sequence[str]) -> dict[str, str]:
    """Each scenario's best behavior (ties: the earlier in ``order``): the oracle's choices, to drive again."""
    return {t: _argmax(per, order) for t, per in scores.items()}


def headroom_share(chosen: float | None, fixed: float | None, ceiling: float | None) -> float | None:
    """(chosen − best fixed) / (oracle − best fixed): 1 captures the whole headroom, 0 none, < 0 loses to best
    fixed; None where there is no headroom (the oracle is not above best fixed) or a figure is missing."""
    if None in (chosen, fixed, ceiling) or ceiling - fixed <= 1e-9:
        return None
    return (chosen - fixed) / (ceiling - fixed)


def regret(chosen: Mapping[str, float], scores: Scores, types: Mapping[str, str]) -> dict[str, float]:
    """Mean (oracle − chosen) per type over the scenarios ``chosen`` scores, and under ``'total'``."""
    best = oracle(scores)
    missing = sorted(set(chosen) - set(best))
    if missing:
        raise ConfigError(f'no library scores for scenario {missing[0]} ({len(missing)} missing)')
    gaps: dict[str, list[float]] = {}
    for token, score in chosen.items():
        gaps.setdefault(types[token], []).append(best[token] - score)
    out = {t: float(np.mean(v)) for t, v in sorted(gaps.items())}
    if chosen:
        out['total'] = float(np.mean([best[t] - s for t, s in chosen.items()]))
    return out


#: bootstrap draws and the interval's level of :func:`paired_difference`, and the CLS-NR difference below
#: which it counts two scores of a scenario as the same
DRAWS, LEVEL, SAME = 4000, 0.95, 0.01


def paired_difference(
    chosen: Mapping[str, float], rival: Mapping[str, float], draws: int = DRAWS, level: float = LEVEL, seed: int = 0
) -> dict:
    """``chosen`` − ``rival`` over the scenarios both score (token -> score): the mean, and the percentile
    bootstrap interval of the mean at ``level`` (scenarios drawn with replacement, ``draws`` times, seeded, so
    one result gives one interval). Why paired: both drive the same scenarios, and most of a split's variance
    is between scenarios, which the difference cancels. ``n``: the scenarios compared, ``changed``: those
    whose scores differ by more than ``SAME`` (two runs of one behavior can differ in the last digits)."""
    tokens = sorted(set(chosen) & set(rival))
    if not tokens:
        raise ConfigError('paired difference: no scenario scored by both')
    if draws < 1 or not 0.0 < level < 1.0:
        raise ConfigError(f'paired difference: draws must be >= 1 and level in (0, 1), got {draws}, {level}')
    d = np.array([chosen[t] - rival[t] for t in tokens], float)
    rng = np.random.default_rng(seed)
    boot = d[rng.integers(0, len(d), size=(draws, len(d)))].mean(axis=1)
    low, high = np.quantile(boot, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return {
        'mean': float(d.mean()),
        'low': float(low),
        'high': float(high),
        'level': level,
        'n': len(tokens),
        'changed': int(np.count_nonzero(np.abs(d) > SAME)),
    }


@dataclass(frozen=True)
class RivalRow:
    """One row of the table: a scenario type, or ``'total'``."""

    n: int
    default: float
    best_fixed: float
    best_per_type: float
    oracle: float
    fine: int
    fixed: int
    unfixed: int
    per_type_behavior: str | None  # the type's chosen behavior (None in the total row)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class RivalTable:
    """The rivals on one split. ``fixed_behavior`` and ``per_type_behaviors`` say what was chosen and
    ``chosen_on`` where (``'hindsight'`` when on the scored scenarios themselves)."""

    order: tuple[str, ...]
    fixed_behavior: str
    per_type_behaviors: dict[str, str]
    chosen_on: str
    rows: dict[str, RivalRow]  # type -> row, then 'total'
    means: dict[str, float] | None  # every behavior's mean on this split; None when resolved to the oracle

    @property
    def headroom(self) -> float:
        """Oracle − best fixed over the whole split."""
        return self.rows['total'].oracle - self.rows['total'].best_fixed

    def to_dict(self) -> dict:
        return {
            'order': list(self.order),
            'fixed_behavior': self.fixed_behavior,
            'per_type_behaviors': self.per_type_behaviors,
            'chosen_on': self.chosen_on,
            'rows': {k: r.to_dict() for k, r in self.rows.items()},
            'means': self.means,
            'headroom': self.headroom,
        }


def rival_table(
    scores: Scores,
    types: Mapping[str, str],
    order: Sequence[str],
    fixed: str | None = None,
    per_type: Mapping[str, str] | None = None,
    chosen_on: str = 'hindsight',
) -> RivalTable:
    """The rivals' table of one split. ``fixed`` / ``per_type``: the behaviors chosen elsewhere (the
    learning splits); left out, they are chosen on ``scores`` themselves (hindsight), which needs every
    behavior's score. With them given, ``scores`` may be resolved to the oracle (module doc), and the table
    then has no per-behavior ``means``. A type that the other split lacks falls back to ``fixed``."""
    order = tuple(order)
    if not scores:
        raise ConfigError('no scenarios in the library scores')
    if fixed is None:
        check_complete(scores, order)
    fixed = fixed or best_fixed(scores, order)
    chosen_types = dict(per_type) if per_type is not None else best_per_type(scores, types, order)
    for b in (fixed, *chosen_types.values()):
        if b not in order:
            raise ConfigError(f'behavior {b} is not in the library')
    check_resolved(scores, order, rival_behaviors({t: types[t] for t in scores}, fixed, chosen_types))
    best = oracle(scores)
    default = order[0]
    by_type: dict[str, list[str]] = {}
    for token in sorted(scores):
        by_type.setdefault(types[token], []).append(token)

    def row(tokens: list[str], type_behavior) -> RivalRow:
        def pick(t: str) -> str:
            return type_behavior or chosen_types.get(types[t], fixed)

        return RivalRow(
            n=len(tokens),
            default=float(np.mean([scores[t][default] for t in tokens])),
            best_fixed=float(np.mean([scores[t][fixed] for t in tokens])),
            best_per_type=float(np.mean([scores[t][pick(t)] for t in tokens])),
            oracle=float(np.mean([best[t] for t in tokens])),
            fine=sum(scores[t][default] >= PASS for t in tokens),
            fixed=sum(scores[t][default] < PASS <= best[t] for t in tokens),
            unfixed=sum(best[t] < PASS for t in tokens),
            per_type_behavior=type_behavior,
        )

    rows = {t: row(tokens, chosen_types.get(t, fixed)) for t, tokens in sorted(by_type.items())}
    rows['total'] = row(sorted(scores), None)
    return RivalTable(
        order,
        fixed,
        {t: chosen_types.get(t, fixed) for t in by_type},
        chosen_on,
        rows,
        means(scores, order) if is_complete(scores, order) else None,
    )


def _short(identity: str) -> str:
    return identity.split('@', maxsplit=1)[0]


def markdown_lines(table: RivalTable, split: str) -> list[str]:
    """The table as markdown: per type and in total, default / best fixed / best per type / oracle (0-100)."""
    where = 'in hindsight, on this split' if table.chosen_on == 'hindsight' else f'on {table.chosen_on}'
    lines = [
        f'{split}: {table.rows["total"].n} scenarios x {len(table.order)} library behaviors. Best fixed '
        f'`{_short(table.fixed_behavior)}` and the best per type chosen {where}; the oracle is each '
        "scenario's best behavior in hindsight, a ceiling, not a planner. fine / fixed / unfixed: the default "
        f'passes {PASS:.0f} / only another behavior does / none does.',
        '',
        '| type | n | default | best fixed | best per type (behavior) | oracle | oracle − best fixed | fine | fixed | unfixed |',
        '|---|---|---|---|---|---|---|---|---|---|',
    ]
    for name, r in table.rows.items():
        label = f'**{name}**' if name == 'total' else name
        per_type = f'{r.best_per_type:.2f}' + (f' (`{_short(r.per_type_behavior)}`)' if r.per_type_behavior else '')
        lines.append(
            f'| {label} | {r.n} | {r.default:.2f} | {r.best_fixed:.2f} | {per_type} | {r.oracle:.2f} | '
            f'{r.oracle - r.best_fixed:+.2f} | {r.fine} | {r.fixed} | {r.unfixed} |'
        )
    return lines
