"""nuPlan-style closed-loop simulator, CLS-NR metrics, evaluation runner, synthetic benchmark generator; sim-bridge node."""
