"""The evaluation runner: scenarios x one planner -> per-scenario results, summary.json and report.md."""

from lilo_sim_bridge.evaluation.runner import evaluate, run_task, scenario_task

__all__ = ['evaluate', 'run_task', 'scenario_task']
