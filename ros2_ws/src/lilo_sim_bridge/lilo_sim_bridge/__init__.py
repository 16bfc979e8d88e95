"""nuPlan-style closed-loop simulator, CLS-NR metrics, evaluation runner and evaluation runner; sim-bridge node."""
