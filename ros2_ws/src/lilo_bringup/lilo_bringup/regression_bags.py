"""The committed rosbag-replay regression bags: what they hold and how they are (re-)recorded.

Each bag is one closed-loop run of the whole graph (every installed node of :mod:`lilo_bringup.nodes`) over
one whole scenario of the generated ``val14`` split (1 scenario per type, the generator's default seed — the
same data as the tests' ``small_dataset`` fixture), so its ``ScenarioResult`` carries the real CLS-NR score
the replay test compares against. The scene tensors are not recorded (they would be most of each bag; the
replay rebuilds them through the perception node and checks the embeddings computed from them). The encoder
runs an untrained model initialised from :data:`CHECKPOINT_SEED`, so the bags do not depend on a trained
checkpoint being present; the replay test rebuilds the same weights.

Re-record after an intended behavior change with ``scripts/record_regression_bags.sh``.
"""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

SPLIT = 'val14'
SCENARIO_TYPES = ('starting_left_turn', 'waiting_for_pedestrian_to_cross')
CHECKPOINT_SEED = 0
BAGS_DIR = Path(__file__).resolve().parents[4] / 'tests' / 'bags'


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


def record_regression_bags(data_dir: str | Path, out_dir: str | Path = BAGS_DIR) -> list[Path]:
    """Record one bag per scenario type into ``out_dir`` (replacing bags of the same name)."""
    from lilo_bringup.graph_runner import build_graph, run_graph

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    with tempfile.TemporaryDirectory() as tmp:
        checkpoint = seeded_checkpoint(Path(tmp) / 'seeded.pt')
        for scenario_type in SCENARIO_TYPES:
            target = out_dir / bag_name(scenario_type)
            if target.exists():
                shutil.rmtree(target)
            graph = build_graph(
                data_dir,
                SPLIT,
                per_type=1,
                types=[scenario_type],
                overrides={'encoder_node': {'checkpoint': str(checkpoint)}},
            )
            run_graph(graph, record=target)
            written.append(target)
    return written
