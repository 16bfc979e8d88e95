"""PDM-Closed behavior planner with behavior parameters; planner node."""
