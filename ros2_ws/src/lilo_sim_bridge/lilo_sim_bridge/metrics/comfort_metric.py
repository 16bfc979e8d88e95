"""``ego_is_comfortable`` (weight 2): the six within-bound metrics of :mod:`lilo_common.comfort`."""

from __future__ import annotations

import numpy as np

from lilo_common.comfort import DEVKIT_BOUNDS, DEVKIT_FILTER, SIGNALS, comfort_signals, within_bounds
from lilo_sim_bridge.metrics.context import MetricContext, MetricResult

NAME = 'ego_is_comfortable'


def ego_is_comfortable(ctx: MetricContext) -> MetricResult:
    signals = comfort_signals(ctx.states, ctx.dt_s, ctx.vehicle, DEVKIT_FILTER)
    ok = within_bounds(signals, DEVKIT_BOUNDS)
    stats = {f'{name}_within_bounds': bool(ok[name]) for name in SIGNALS}
    stats.update({f'max_abs_{name}': float(np.max(np.abs(signals[name]))) for name in SIGNALS})
    return MetricResult(NAME, 1.0 if all(ok.values()) else 0.0, stats)
