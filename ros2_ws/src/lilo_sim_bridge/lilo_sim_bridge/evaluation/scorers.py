"""Scorers for the generator's hard-split selection, registered as ``lilo.scorers`` entry points.

lilo_scenarios selects test14-hard and learn14-hard as planTF built Test14-hard: it scores a candidate pool
with PDM-Closed at its default behavior and keeps the lowest. It depends only on lilo_common, so it finds
this function through the entry point (group ``lilo.scorers``, name ``pdm_closed``) instead of importing it.
"""

from __future__ import annotations

from lilo_common.nuplan_db.scenario_builder import discover_scenarios
from lilo_sim_bridge.evaluation.runner import evaluate


def pdm_closed(db_paths, maps_root, workers: int = 1) -> dict[str, float | None]:
    """{log name: CLS-NR score on 0-100 of PDM-Closed (default behavior) on the log's scenario, or None
    when its simulation failed}: the evaluation runner, on ``workers`` local processes."""
    refs = discover_scenarios(db_paths)
    summary = evaluate('pdm_closed', refs, maps_root, workers=workers, progress=True)
    return {
        r['log_name']: None if r['score'] is None else round(100.0 * r['score'], 4)
        for r in summary['scenarios'].values()
    }
