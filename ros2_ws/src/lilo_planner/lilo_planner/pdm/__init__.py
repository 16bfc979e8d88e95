"""PDM-Closed, re-implemented vectorised: observation, proposals, simulation, scoring, emergency brake."""
