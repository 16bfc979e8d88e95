"""What every ``lilo experiment`` shares: the dataset, the evaluations, the token ledger and the report files.

An experiment learns only from ``train`` and ``learn14-hard`` and scores only on ``val14`` and
``test14-hard`` (DESIGN.md). :class:`Experiment` keeps the ledger: every token a memory learns from goes
through :meth:`Experiment.learned`, every token scored through :meth:`Experiment.evaluate`, and
:meth:`Experiment.finish` refuses (``HeldOutViolation``) to write a report when the two sets intersect.

Evaluations are written under ``OUT/evals/<tag>/`` with the evaluation runner's own files and resumed from
there, so a rerun of the same command simulates nothing it already has; the memories keep their own
simulation cache. The same command and seed give the same numbers.
"""

from __future__ import annotations

import json
import os
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lilo_common.atomic import atomic_path, write_text_atomic
from lilo_common.dataset import load_split, maps_root
from lilo_common.errors import ConfigError, LiloError
from lilo_common.nuplan_db.scenario_builder import ScenarioRef

LEARN_SPLITS = ('train', 'learn14-hard')
SCORED_SPLITS = ('val14', 'test14-hard')
#: OUT/drives: the drives of PDM-Closed, LiloDriver and the scored splits' library, by scenario and behavior
#: (lilo_sim_bridge.evaluation.drives)
DRIVES_DIR = 'drives'

#: The lifelong protocol's rare types, in the order the memory meets them (DESIGN.md, Table II).
RARE_TYPES = {
    'W': 'waiting_for_pedestrian_to_cross',
    'N': 'near_multiple_vehicles',
    'C': 'changing_lane',
    'T': 'traversing_pickup_dropoff',
}


class HeldOutViolation(LiloError):
    """A scored token was also learned from: the report would not be held out."""


def common_types() -> list[str]:
    from lilo_scenarios.situations import SCENARIO_TYPES

    return [t for t in SCENARIO_TYPES if t not in RARE_TYPES.values()]


@dataclass
class Sizes:
    """Scenarios per type of each split (default: the 20-per-type splits; ``--small``: CI sizes)."""

    per_type: dict[str, int]
    types: list[str] | None = None  # None: all 14
    grid: str = 'default'
    pool_factor: int | None = None  # candidates per hard-split scenario (None: the generator's default)
    halving: bool = False  # evolve by successive halving instead of the full grid

    @classmethod
    def default(cls) -> Sizes:
        return cls({'train': 20, 'learn14-hard': 20, 'val14': 20, 'test14-hard': 20})


@dataclass
class Experiment:
    name: str
    out: Path
    data: Path
    sizes: Sizes
    seed: int = 0
    workers: int | None = None
    ray: str | None = None
    reasoner: str = 'llama_cpp'  # LiloDriver's reasoner backend
    model: str | None = None  # its GGUF (None: the backend's default)
    wall_clock: bool = False  # the vehicle's wall-clock deadline instead of lockstep reasoning
    tuned: set[str] = field(default_factory=set)
    scored: set[str] = field(default_factory=set)
    started: float = field(default_factory=time.perf_counter)
    wall: dict[str, float] = field(default_factory=dict)  # seconds by phase (:meth:`timed`)

    @contextmanager
    def timed(self, phase: str):
        """Add the block's wall time to ``phase``: the report says where the experiment's time went."""
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.wall[phase] = self.wall.get(phase, 0.0) + time.perf_counter() - t0

    # -- data ---------------------------------------------------------------------------------------------
    def ensure_splits(self, splits) -> None:
        """Generate the splits that ``self.data`` lacks or holds incomplete (an interrupted generation, e.g.
        during a hard split's selection), deterministic for the seed, each at its size. A split already there
        must be this seed's draw at this size (or logs the generator did not write, such as nuPlan's); another
        draw is a DataError naming the folder (:func:`lilo_scenarios.generate.existing_draw`)."""
        from lilo_scenarios.generate import generate_split

        for split in splits:
            with self.timed('data'):
                generate_split(
                    split,
                    self.data,
                    per_type=self.sizes.per_type[split],
                    seed=self.seed,
                    workers=self.workers or min(2, os.cpu_count() or 1),
                    reuse=True,
                    **({'types': tuple(self.sizes.types)} if self.sizes.types else {}),
                    **({'pool_factor': self.sizes.pool_factor} if self.sizes.pool_factor else {}),
                )

    def refs(self, split: str, types=None) -> list[ScenarioRef]:
        types = list(types) if types is not None else self.sizes.types
        return load_split(self.data, split, types=types, per_type=self.sizes.per_type.get(split))

    @property
    def maps_root(self) -> Path:
        return maps_root(self.data)

    def lilodriver_options(self, memory, reasoner: str | None = None, lockstep: bool | None = None) -> dict:
        """The ``lilo eval`` options of LiloDriver on ``memory`` with this experiment's reasoner and model.

        Lockstep unless ``--wall-clock``: the simulation waits for the model, so a scenario's decisions, and its
        score, do not depend on how busy the machine is; the latencies are still recorded."""
        lockstep = not self.wall_clock if lockstep is None else lockstep
        return (
            {'memory': str(memory), 'reasoner': reasoner or self.reasoner}
            | ({'model': self.model} if self.model else {})
            | ({'lockstep': True} if lockstep else {})
        )

    # -- the ledger -----------------------------------------------------------------------------------------
    def learned(self, split: str, refs: list[ScenarioRef]) -> list[ScenarioRef]:
        if split not in LEARN_SPLITS:
            raise HeldOutViolation(f'{self.name}: the memory may learn from {", ".join(LEARN_SPLITS)}, not {split!r}')
        self.tuned |= {r.token for r in refs}
        return refs

    def scoring(self, split: str, refs) -> None:
        """Record ``refs`` as scored; only a scored split may be (an evaluation, the rivals' oracle)."""
        if split not in SCORED_SPLITS:
            raise HeldOutViolation(f'{self.name}: scores are on {", ".join(SCORED_SPLITS)}, not {split!r}')
        self.scored |= {r.token for r in refs}

    def evaluate(self, tag: str, planner: str, split: str, refs, options: dict | None = None) -> dict:
        """The runner's summary of ``planner`` on ``refs`` (results kept in OUT/evals/<tag>/<split>; the drives of
        PDM-Closed and LiloDriver in OUT/drives, reused by every evaluation and library run of the same behavior
        on a scenario)."""
        from lilo_sim_bridge.evaluation.results import load_finished
        from lilo_sim_bridge.evaluation.runner import evaluate
        from lilo_sim_bridge.planner_registry import planner_identity

        self.scoring(split, refs)
        options = planner_identity(planner, options)  # LiloDriver: its memory by content, not by path
        out = self.out / 'evals' / tag / split
        with self.timed(f'evaluate {planner}'):
            summary = evaluate(
                planner,
                refs,
                self.maps_root,
                workers=self.workers,
                out=out,
                use_ray=self.ray is not None,
                ray_address=self.ray,
                resume=True,
                split=split,
                progress=False,
                planner_options=options,
                drive_cache=self.out / DRIVES_DIR,
            )
        wanted = {r.token for r in refs}
        finished = load_finished(out, planner, options)
        summary['results'] = [r for t, r in sorted(finished.items()) if t in wanted]
        return summary

    def check_held_out(self) -> None:
        both = sorted(self.tuned & self.scored)
        if both:
            raise HeldOutViolation(
                f'{self.name}: {len(both)} scored token(s) were also tuned on, e.g. {", ".join(both[:3])}'
            )

    # -- output ---------------------------------------------------------------------------------------------
    def figure_path(self, name: str) -> Path:
        (self.out / 'figures').mkdir(parents=True, exist_ok=True)
        return self.out / 'figures' / name

    def save_figure(self, fig, name: str) -> str:
        with atomic_path(self.figure_path(name)) as tmp:
            fig.savefig(tmp, dpi=110, bbox_inches='tight')
        return f'figures/{name}'

    def finish(self, payload: dict, lines: list[str], command: str) -> dict:
        """Check the ledger, then write OUT/<name>.json and OUT/<name>.md; returns the payload written."""
        self.check_held_out()
        payload = {
            'experiment': self.name,
            'command': command,
            'seed': self.seed,
            'sizes': self.sizes.per_type,
            'types': self.sizes.types,
            'grid': self.sizes.grid,
            'halving': self.sizes.halving,
            **payload,
            'tuned_tokens': sorted(self.tuned),
            'scored_tokens': sorted(self.scored),
            'wall_s': round(time.perf_counter() - self.started, 1),
        }
        phases = {k: round(v, 1) for k, v in self.wall.items()}
        payload['wall_s_by_phase'] = {**phases, 'other': round(payload['wall_s'] - sum(phases.values()), 1)}
        write_text_atomic(self.out / f'{self.name}.json', json.dumps(payload, indent=1, sort_keys=True))
        head = [
            f'# lilo experiment {self.name}',
            '',
            f'Command: `{command}` (seed {self.seed}); sizes per type: '
            + ', '.join(f'{k} {v}' for k, v in self.sizes.per_type.items())
            + f'; grid `{self.sizes.grid}`{" (successive halving)" if self.sizes.halving else ""}; '
            f'wall time {payload["wall_s"]:.0f} s ('
            + ', '.join(f'{k} {v:.0f} s' for k, v in payload['wall_s_by_phase'].items())
            + ').',
            '',
        ]
        tail = [
            '',
            '## Held out',
            '',
            f'The memories learned from {len(self.tuned)} token(s) of {", ".join(LEARN_SPLITS)}; '
            f'{len(self.scored)} token(s) of {", ".join(SCORED_SPLITS)} were scored; they share none '
            f'(the command fails otherwise). Both lists are in `{self.name}.json`.',
            '',
        ]
        write_text_atomic(self.out / f'{self.name}.md', '\n'.join(head + lines + tail))
        return payload


def type_scores(summary: dict) -> dict[str, float]:
    return dict(summary['per_type'])


def token_scores(summary: dict) -> dict[str, float]:
    """Each finished scenario's CLS-NR (0-1) by token: the per-scenario baseline of decision_stats."""
    return {r['token']: r['score'] for r in summary['results'] if r['status'] == 'ok'}


def group_score(summary: dict, types) -> float | None:
    """Mean CLS-NR (0-100) over the scenarios of ``types`` (None when there is none)."""
    scores = [100.0 * r['score'] for r in summary['results'] if r['status'] == 'ok' and r['scenario_type'] in types]
    return round(float(np.mean(scores)), 4) if scores else None


def markdown_table(header: list[str], rows: list[list]) -> list[str]:
    def fmt(v):
        if v is None:
            return '–'
        return f'{v:.2f}' if isinstance(v, float) else str(v)

    return ['| ' + ' | '.join(header) + ' |', '|' + '---|' * len(header)] + [
        '| ' + ' | '.join(fmt(v) for v in row) + ' |' for row in rows
    ]


def check_sizes(per_type: int | None) -> None:
    if per_type is not None and per_type < 1:
        raise ConfigError(f'--per-type must be >= 1, got {per_type}')
