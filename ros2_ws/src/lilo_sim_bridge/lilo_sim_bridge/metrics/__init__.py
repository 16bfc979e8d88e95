"""nuPlan's closed-loop non-reactive score (CLS-NR), one module per metric, as the devkit code computes it."""

from lilo_sim_bridge.metrics.aggregate import CLS_NR_MULTIPLIERS, CLS_NR_WEIGHTS, aggregate, scenario_score
from lilo_sim_bridge.metrics.engine import METRIC_NAMES, compute_metrics

__all__ = ['CLS_NR_MULTIPLIERS', 'CLS_NR_WEIGHTS', 'METRIC_NAMES', 'aggregate', 'compute_metrics', 'scenario_score']
