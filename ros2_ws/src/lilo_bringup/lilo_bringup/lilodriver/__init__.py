"""LiloDriver as one planner: perception -> encoder -> memory retrieval -> reasoner -> PDM-Closed."""
