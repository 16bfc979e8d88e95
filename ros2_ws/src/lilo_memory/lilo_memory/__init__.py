"""Scenario memory bank, clustering and planner generation; memory node."""
