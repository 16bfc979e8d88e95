"""The committed rosbag-replay regression bags and their memory: what they hold and how they are (re-)recorded.

Each bag is one closed-loop run of the six-node LiloDriver graph (sim_bridge, perception, encoder, memory,
reasoner, planner) over one whole scenario of the generated ``val14`` split (1 scenario per type, the
generator's default seed — the same data as the tests' ``small_dataset`` fixture), so its ``ScenarioResult``
carries the real CLS-NR score the replay test compares against. The scene tensors are not recorded (they would
be most of each bag; the replay rebuilds them through the perception node and checks the embeddings computed
from them). The encoder runs an untrained model initialised from :data:`CHECKPOINT_SEED`, so the bags do not
depend on a trained checkpoint being present; the replay test rebuilds the same weights (the same bytes, so the
same file hash the memory names).

The memory (:data:`MEMORY_FILE`, committed beside the bags) is built as any memory is, from data the bags never
replay: the generated ``train`` split's right turns (:data:`MEMORY_TYPES`, :data:`MEMORY_PER_TYPE`, seed 0),
embedded with the seeded encoder, each driven once with the default behavior, then evolved with the ``small``
grid and the default memory config, and every record's outcome vector filled over the small grid's library
(``lilo memory outcomes --top all``), as the experiments and ``make demo`` fill theirs. Right turns, because
there the grid's ``small-01`` (longer gap, gentler acceleration, 1.15 x the speed limit) really beats the
default: one cluster proves it on its validation members. With one train scenario per type the small grid proves nothing (the default wins every cluster's
tuning members, or the winner loses on validation), and the bags would then only ever replay the default. The
full outcome vectors make ``crawl`` the memory's best fixed behavior, the evidence rule's anchor: the val14 right
turn falls in the proving cluster and the pedestrian crossing in none (its nearest are right turns), and both
bags drive ``crawl`` (where the crossing's neighbours' own vote names another behavior); the replay catches a
change of the memory's content, its estimates or the reasoner's rule.
The replay serves the memory through :func:`serving_copy`, which keeps that content across code versions.

The reasoner backend is ``memory_vote``: deterministic and the same on every machine. An LLM's greedy decode
depends on the llama.cpp build and the CPU's kernels, and its wall-clock deadline falls back to the vote on a
slower or busier machine, so an LLM's decisions are not a regression baseline.

Re-record after an intended behavior change with ``scripts/record_regression_bags.sh``.
"""

from __future__ import annotations

import os
import shutil
import sqlite3
import tempfile
from pathlib import Path

from lilo_common.errors import DataError

SPLIT = 'val14'
SCENARIO_TYPES = ('starting_right_turn', 'waiting_for_pedestrian_to_cross')
DATA_SEED = 0
CHECKPOINT_SEED = 0
BAGS_DIR = Path(__file__).resolve().parents[4] / 'tests' / 'bags'
MEMORY_FILE = 'memory.db'
MEMORY_SPLIT = 'train'  # never val14: the bags replay it
MEMORY_TYPES = ('starting_right_turn',)
MEMORY_PER_TYPE = 12
MEMORY_GRID = 'small'
REASONER = 'memory_vote'


def seeded_checkpoint(path: str | Path, seed: int = CHECKPOINT_SEED) -> Path:
    """An untrained encoder checkpoint with deterministic weights (the packaged encoder and perception
    configs, the 14 scenario types as classes)."""
    import torch

    from lilo_encoder.checkpoint import EncoderCheckpoint, save_checkpoint
    from lilo_encoder.config import load_config as load_encoder_config
    from lilo_encoder.model import SceneEncoder
    from lilo_perception.config import load_config as load_perception_config

    config = load_encoder_config()
    classes = list(config.scenario_types)
    torch.manual_seed(seed)
    model = SceneEncoder(config.model, len(classes))
    path = Path(path)
    save_checkpoint(path, EncoderCheckpoint(model, config, load_perception_config(), classes))
    return path


def bag_name(scenario_type: str) -> str:
    return f'{SPLIT}_{scenario_type}'


def generate_inputs(data_dir: str | Path) -> None:
    """The generated data the bags replay (val14, 1 per type) and the memory learns from (train)."""
    from lilo_scenarios.generate import generate_split

    generate_split(SPLIT, data_dir, per_type=1, seed=DATA_SEED, workers=1)
    generate_split(MEMORY_SPLIT, data_dir, per_type=MEMORY_PER_TYPE, seed=DATA_SEED, workers=1, types=MEMORY_TYPES)


def build_memory(data_dir: str | Path, checkpoint: str | Path, path: str | Path, workers: int = 2) -> dict:
    """The bags' memory at ``path`` (see the module doc); returns the evolve report. DataError if no cluster
    proves a behavior."""
    from lilo_memory.evolve import evolve
    from lilo_memory.operations import add_from_dataset, init_memory
    from lilo_memory.outcomes import fill_outcomes

    path = Path(path)
    with init_memory(path, checkpoint) as bank:
        add_from_dataset(bank, data_dir, MEMORY_SPLIT, types=MEMORY_TYPES, workers=workers)
        report = evolve(bank, data_dir, grid=MEMORY_GRID, workers=workers)
        fill_outcomes(bank, data_dir, grid=MEMORY_GRID, workers=workers, progress=False)
        proven = [c.id for c in bank.clusters.values() if c.proven is not None]
    if not proven:
        raise DataError(f'memory {path}: no cluster proved a behavior; the bags would only replay the default')
    return report


def as_one_file(memory: Path) -> None:
    """Make a closed memory one file that stays one file: in WAL mode even a read-only open creates -wal and
    -shm beside it. Leaving WAL checkpoints the log into the file; a writer's open (MemoryBank.open, as the
    memory node's) turns WAL on again, so the tests serve a copy."""
    conn = sqlite3.connect(memory)
    try:
        conn.execute('PRAGMA journal_mode=DELETE')
    finally:
        conn.close()
    leftovers = sorted(p.name for p in memory.parent.glob(f'{memory.name}-*'))
    if leftovers:
        raise DataError(f'memory {memory}: {", ".join(leftovers)} left beside it; it would not be one file')


def serving_copy(target: str | Path, memory: str | Path = BAGS_DIR / MEMORY_FILE) -> Path:
    """A copy of the bags' memory at ``target`` that serves its cached results as it did when recorded.

    The memory is an input of the replay. It keys its cache by the code version (lilo_memory.code_version),
    which any edit of lilo_common, lilo_planner or lilo_sim_bridge changes; the committed file would then serve
    no result, the neighbours' winners and gains the reasoner votes with would vanish, and a decision resting
    on them would change with no behavior change. The copy's results are re-stamped with the running code
    version (the file holds one); what the nodes compute from them is what the replay checks."""
    from lilo_memory.code_version import code_version

    target = Path(target)
    shutil.copyfile(memory, target)
    conn = sqlite3.connect(target)
    try:
        versions = [v for (v,) in conn.execute('SELECT DISTINCT code_version FROM results')]
        if len(versions) != 1:
            raise DataError(f'memory {memory}: results of {len(versions)} code versions, expected one')
        with conn:
            conn.execute('UPDATE results SET code_version = ?', (code_version(),))
    finally:
        conn.close()
    return target


def lilodriver_parameters(memory: str | Path, checkpoint: str | Path, lockstep: bool = False) -> dict[str, dict]:
    """Each LiloDriver node's parameters in the bags' graph (the seeded checkpoint, the memory-vote reasoner)."""
    from lilo_bringup.graph_runner import lilodriver_overrides

    return lilodriver_overrides(str(memory), REASONER, checkpoint=str(checkpoint), lockstep=lockstep)


def bag_graph(data_dir: str | Path, memory: str | Path, checkpoint: str | Path, lockstep: bool = False, **scenarios):
    """The six-node graph the bags are recorded with; ``scenarios``: build_graph's per_type, types or tokens;
    ``lockstep``: with the lockstep parameters a DDS run takes (bringup --lockstep)."""
    from lilo_bringup.graph_runner import LILODRIVER_NODES, build_graph

    return build_graph(
        data_dir,
        SPLIT,
        nodes=LILODRIVER_NODES,
        overrides=lilodriver_parameters(memory, checkpoint, lockstep),
        **scenarios,
    )


def record_regression_bags(data_dir: str | Path, out_dir: str | Path = BAGS_DIR, workers: int = 2) -> list[Path]:
    """Build the memory and record one bag per scenario type of ``data_dir`` (see :func:`generate_inputs`),
    then replace the memory and the bags in ``out_dir`` (nothing is replaced if a step fails; other bags there
    are removed). Returns the memory file and the bags."""
    from lilo_bringup.graph_runner import run_graph

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix='.recording-', dir=out_dir) as tmp:
        tmp = Path(tmp)
        checkpoint = seeded_checkpoint(tmp / 'seeded.pt')
        memory = tmp / MEMORY_FILE
        build_memory(data_dir, checkpoint, memory, workers)
        made = [memory]
        for scenario_type in SCENARIO_TYPES:
            made.append(tmp / bag_name(scenario_type))
            run_graph(bag_graph(data_dir, memory, checkpoint, per_type=1, types=[scenario_type]), record=made[-1])
        as_one_file(memory)
        written = []
        for item in made:
            target = out_dir / item.name
            if target.is_dir():
                shutil.rmtree(target)
            os.replace(item, target)
            written.append(target)
    for stale in out_dir.iterdir():  # bags of scenario types no longer listed
        if stale not in written and (stale / 'metadata.yaml').is_file():
            shutil.rmtree(stale)
    return written
