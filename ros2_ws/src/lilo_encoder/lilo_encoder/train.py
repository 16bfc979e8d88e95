"""Training: AdamW on L = L_PRO + lambda * L_CLS, seeded, with early stopping on a held-out validation split.

The validation split holds out whole scenarios (all frames of a scenario on one side), stratified by type,
so that early stopping never sees a near-copy of a training frame.
"""

from __future__ import annotations

import copy
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F
from tqdm import tqdm

from lilo_common.errors import DataError
from lilo_encoder.checkpoint import EncoderCheckpoint, save_checkpoint
from lilo_encoder.config import EncoderConfig, load_config
from lilo_encoder.contrastive import drop_rows, nt_xent
from lilo_encoder.features import FeatureSet, load_or_extract
from lilo_encoder.loss import total_loss
from lilo_encoder.model import SceneEncoder
from lilo_encoder.scene_statistics import scene_statistics
from lilo_perception.config import PerceptionConfig
from lilo_perception.config import load_config as load_perception_config


def seed_everything(seed: int) -> np.random.Generator:
    torch.manual_seed(seed)
    return np.random.default_rng(seed)


def split_by_scenario(
    tokens: np.ndarray, labels: np.ndarray, fraction: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Row indices (train, held out): per type, ``fraction`` of its scenarios (at least one if it has two)."""
    held = []
    for t in sorted(set(labels.tolist())):
        scen = np.array(sorted(set(tokens[labels == t].tolist())))
        n = int(round(fraction * len(scen)))
        n = max(n, 1) if len(scen) >= 2 else 0
        held.extend(rng.permutation(scen)[:n].tolist())
    is_held = np.isin(tokens, np.array(held, dtype=tokens.dtype))
    return np.flatnonzero(~is_held), np.flatnonzero(is_held)


def batch_loss(model: SceneEncoder, batch: dict, labels: torch.Tensor, config: EncoderConfig):
    z, logits = model(batch)
    aux = None
    if config.loss.aux_weight > 0:
        aux = (model.aux_head(F.normalize(z, dim=-1)), scene_statistics(batch))
    loss, parts = total_loss(z, logits, model.prototypes, labels, config.loss, aux)
    return loss, parts, logits, z


def train_step(model: SceneEncoder, batch: dict, labels: torch.Tensor, optimizer, config: EncoderConfig) -> dict:
    """One optimiser step. The contrastive term (when on) is a training-only regulariser: its augmented
    views are random, so the validation loss that early stopping watches leaves it out."""
    model.train()
    optimizer.zero_grad(set_to_none=True)
    loss, parts, _, z = batch_loss(model, batch, labels, config)
    lc = config.loss
    if lc.contrastive_weight > 0:
        z_view = model.embed(drop_rows(batch, lc.contrastive_drop))
        l_con = nt_xent(z, z_view, lc.contrastive_temperature)
        loss = loss + lc.contrastive_weight * l_con
        parts = {**parts, 'l_con': float(l_con.detach()), 'loss': float(loss.detach())}
    loss.backward()
    optimizer.step()
    return parts


@torch.inference_mode()
def evaluate_loss(
    model: SceneEncoder, features: FeatureSet, labels: np.ndarray, config: EncoderConfig, batch_size: int = 256
) -> dict:
    model.eval()
    total, correct, n = 0.0, 0, len(features)
    for start in range(0, n, batch_size):
        idx = np.arange(start, min(n, start + batch_size))
        y = torch.from_numpy(labels[idx])
        loss, _, logits, _ = batch_loss(model, features.batch(idx), y, config)
        total += float(loss) * len(idx)
        correct += int((logits.argmax(dim=1) == y).sum())
    return {'loss': total / max(n, 1), 'accuracy': correct / max(n, 1)}


def train_model(
    features: FeatureSet, classes: list[str], config: EncoderConfig, progress: bool = True
) -> tuple[SceneEncoder, dict]:
    """Train on ``features`` (all rows' labels must be in ``classes``); returns the best model by val loss."""
    tc = config.training
    torch.set_num_threads(tc.threads)
    rng = seed_everything(tc.seed)
    index = {c: i for i, c in enumerate(classes)}
    y_all = np.array([index[t] for t in features.labels], dtype=np.int64)
    train_idx, val_idx = split_by_scenario(features.tokens, features.labels, tc.val_fraction, rng)
    if len(train_idx) == 0:
        raise DataError('no training rows left after the validation split')
    val = features.subset(val_idx) if len(val_idx) else None
    model = SceneEncoder(config.model, len(classes))
    optimizer = torch.optim.AdamW(model.parameters(), lr=tc.learning_rate, weight_decay=tc.weight_decay)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=tc.epochs)
    best, best_state, stale, history = float('inf'), None, 0, []
    bar = tqdm(range(tc.epochs), desc='train encoder', unit='epoch', disable=not progress)
    for epoch in bar:
        order = train_idx[rng.permutation(len(train_idx))]
        sums: dict[str, float] = {}
        for start in range(0, len(order), tc.batch_size):
            idx = np.sort(order[start : start + tc.batch_size])
            parts = train_step(model, features.batch(idx), torch.from_numpy(y_all[idx]), optimizer, config)
            for k, v in parts.items():
                sums[k] = sums.get(k, 0.0) + v * len(idx)
        schedule.step()
        row = {'epoch': epoch + 1, **{k: v / len(order) for k, v in sums.items()}}
        if val is not None:
            v = evaluate_loss(model, val, y_all[val_idx], config)
            row.update(val_loss=v['loss'], val_accuracy=v['accuracy'])
        history.append(row)
        score = row.get('val_loss', row['loss'])
        bar.set_postfix(
            loss=f'{row["loss"]:.3f}',
            val_loss=f'{row.get("val_loss", float("nan")):.3f}',
            val_acc=f'{row.get("val_accuracy", float("nan")):.3f}',
        )
        if score < best - 1e-4:
            best, best_state, stale = score, copy.deepcopy(model.state_dict()), 0
        else:
            stale += 1
            if stale >= tc.patience:
                break
    model.load_state_dict(best_state)
    model.eval()
    best_row = min(history, key=lambda r: r.get('val_loss', r['loss']))
    return model, {
        'history': history,
        'best': best_row,
        'train_rows': int(len(train_idx)),
        'val_rows': int(len(val_idx)),
    }


def train_from_dataset(
    data_dir: Path,
    out: Path,
    split: str = 'train',
    exclude_types=(),
    epochs: int | None = None,
    per_type: int | None = None,
    config_path: Path | None = None,
    seed: int | None = None,
    cache_dir: Path | None = None,
    perception: PerceptionConfig | None = None,
) -> dict:
    """`lilo encoder train`: extract (or reuse) features of a split, train, write the checkpoint."""
    config = load_config(config_path)
    overrides = {k: v for k, v in (('epochs', epochs), ('seed', seed)) if v is not None}
    if overrides:
        config = replace(config, training=replace(config.training, **overrides))
    perception = perception or load_perception_config()
    exclude = set(exclude_types)
    unknown = sorted(exclude - set(config.scenario_types))
    if unknown:
        raise DataError(
            f'--exclude-types: unknown scenario type(s) {", ".join(unknown)} '
            f'(known: {", ".join(config.scenario_types)})'
        )
    features = load_or_extract(
        data_dir, split, perception, config.features.iterations, per_type=per_type, cache_dir=cache_dir
    )
    if exclude:
        features = features.subset(np.flatnonzero(~np.isin(features.labels, sorted(exclude))))
    if len(features) == 0:
        raise DataError(f'no frames left in {data_dir} split {split} after excluding {sorted(exclude)}')
    classes = config.class_order(features.labels.tolist())
    model, info = train_model(features, classes, config)
    best = info['best']
    metrics = {
        'epochs_run': len(info['history']),
        'best_epoch': best['epoch'],
        'train_rows': info['train_rows'],
        'val_rows': info['val_rows'],
        'val_loss': best.get('val_loss', float('nan')),
        'val_accuracy': best.get('val_accuracy', float('nan')),
    }
    save_checkpoint(out, EncoderCheckpoint(model, config, perception, classes, sorted(exclude), metrics))
    print(
        f'encoder: trained on {info["train_rows"]} frames of {len(classes)} types '
        f'({len(info["history"])} epochs, best {best["epoch"]}); validation accuracy '
        f'{metrics["val_accuracy"]:.3f} on {info["val_rows"]} frames; wrote {out}'
    )
    return metrics
