"""The behavior grid that planner generation searches, and successive halving over it.

A grid file (YAML) names ``axes`` (a ``BehaviorParameters`` field -> the values to try), ``sample`` (how many
behaviors of the full product to draw with ``seed``; null: the whole product) and ``seed``. The default
behavior is always candidate 0, so the search can only find the default or something it measured better.
Packaged grids live in ``grids/``: ``default`` (24 candidates) and ``small`` (3, for tests).

:func:`successive_halving` (Jamieson & Talwalkar 2016): every candidate on the first ``start`` tuning
scenarios, keep the better ``keep`` share, double the scenarios, until one candidate or all scenarios are
left. It asks :func:`score` for means over scenario prefixes, so with the memory's cache a scenario
simulated in an early rung is never simulated again.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from lilo_common.errors import ConfigError
from lilo_planner.behavior import BehaviorParameters, get_preset

GRIDS_DIR = Path(__file__).with_name('grids')


@dataclass(frozen=True)
class Grid:
    name: str
    candidates: tuple[BehaviorParameters, ...]  # default first

    def __len__(self) -> int:
        return len(self.candidates)


def load_grid(spec: str | None = None) -> Grid:
    """A packaged grid name (``default``, ``small``) or a path to a grid YAML file."""
    spec = spec or 'default'
    path = Path(spec) if Path(spec).suffix in ('.yaml', '.yml') else GRIDS_DIR / f'{spec}.yaml'
    if not path.is_file():
        have = ', '.join(sorted(p.stem for p in GRIDS_DIR.glob('*.yaml')))
        raise ConfigError(f'no grid {spec!r} (packaged: {have}; or a path to a .yaml grid file)')
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f'{path}: not valid YAML ({err})') from None
    if not isinstance(data, dict) or not isinstance(data.get('axes'), dict) or not data['axes']:
        raise ConfigError(f'{path}: a grid needs a mapping `axes` of behavior field -> list of values')
    unknown = sorted(set(data) - {'axes', 'sample', 'seed'})
    if unknown:
        raise ConfigError(f'{path}: unknown grid key(s) {", ".join(unknown)} (axes, sample, seed)')
    return build_grid(path.stem, data['axes'], data.get('sample'), int(data.get('seed') or 0), str(path))


def build_grid(name: str, axes: dict, sample: int | None, seed: int, source: str = 'grid') -> Grid:
    default = get_preset('default')
    keys = list(axes)
    for key, values in axes.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f'{source}: axis {key!r} needs a non-empty list of values')
    product = list(itertools.product(*(axes[k] for k in keys)))
    if sample is not None:
        if not isinstance(sample, int) or sample < 1:
            raise ConfigError(f'{source}: sample must be a positive whole number or null, got {sample!r}')
        rng = np.random.default_rng(seed)
        product = [product[i] for i in sorted(rng.choice(len(product), min(sample, len(product)), replace=False))]
    seen = {default.value_hash}
    candidates = [default]
    for values in product:
        changes = {k: tuple(v) if isinstance(v, list) else v for k, v in zip(keys, values, strict=True)}
        try:
            behavior = default.with_values(name=f'{name}-{len(candidates):02d}', **changes)
        except TypeError:
            raise ConfigError(f'{source}: unknown behavior field among {", ".join(keys)}') from None
        BehaviorParameters.from_dict(behavior.to_dict(), source=source)  # validate the values
        if behavior.value_hash not in seen:
            seen.add(behavior.value_hash)
            candidates.append(behavior)
    return Grid(name, tuple(candidates))


Scorer = Callable[[list[BehaviorParameters], list[str]], dict[str, float]]


def full_search(candidates, tokens: list[str], score: Scorer) -> tuple[BehaviorParameters, dict[str, float]]:
    """Every candidate on every tuning scenario; the best mean (ties: earlier candidate, the default first)."""
    means = score(list(candidates), tokens)
    return _best(candidates, means), means


def successive_halving(
    candidates, tokens: list[str], score: Scorer, start: int = 2, keep: float = 0.5
) -> tuple[BehaviorParameters, dict[str, float]]:
    """See the module doc; returns the winner and the last rung's means."""
    alive = list(candidates)
    n = min(max(1, start), len(tokens))
    while True:
        means = score(alive, tokens[:n])
        if len(alive) == 1 or n >= len(tokens):
            return _best(alive, means), means
        ranked = sorted(alive, key=lambda b: (-means[b.value_hash], alive.index(b)))
        alive = [b for b in alive if b in ranked[: max(1, math.ceil(keep * len(alive)))]]
        n = min(2 * n, len(tokens))


def _best(candidates, means: dict[str, float]) -> BehaviorParameters:
    return min(candidates, key=lambda b: (-means[b.value_hash], list(candidates).index(b)))
