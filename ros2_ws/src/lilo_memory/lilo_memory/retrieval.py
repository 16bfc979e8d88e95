"""What one memory look-up returns: the contract between lilo_memory, which fills it, and the memory node, the
reasoner and the LiloDriver planner, which read it. Plain frozen data, so it crosses processes and messages."""

from __future__ import annotations

from dataclasses import dataclass

from lilo_planner.behavior import BehaviorParameters

#: CLS-NR points a behavior must beat the default by to count as better: the memory's acceptance margin for a
#: cluster's proven behavior, and what makes one neighbour's best behavior a win. The best of a grid search on
#: a single scenario beats the default by a fraction of a point almost always, by the luck of the search.
IMPROVEMENT_MARGIN = 1.0


@dataclass(frozen=True)
class Neighbour:
    """One stored experience near the query scene."""

    experience_id: str
    scenario_token: str
    scenario_type: str  # metadata for reports and prompts; retrieval and clustering never read it
    distance: float  # cosine distance 1 - cos(z, z_i)
    cluster_id: int  # -1: noise
    best_behavior: BehaviorParameters  # the behavior that scored best on it
    best_score: float  # CLS-NR (0-100) with best_behavior
    default_score: float  # CLS-NR (0-100) with the default behavior
    description: str  # the motion description stored with it

    def improved(self, margin: float) -> bool:
        """Whether its best behavior beat the default on it by ``margin`` (False when either is not simulated);
        readers pass :attr:`Retrieval.margin`, the margin of the memory that found it."""
        return self.best_score - self.default_score >= margin


@dataclass(frozen=True)
class Estimate:
    """One behavior's estimated CLS-NR gain over the default near the query, from the neighbours' outcome
    vectors (lilo_memory.evidence): what the evidence rule ranks and the reasoner's prompt shows."""

    behavior: BehaviorParameters
    gain: float  # the estimate after shrinkage (points; the default's is 0)
    observed: float  # the neighbours' weighted mean gain before shrinkage (NaN: no neighbour scored it)
    support: int  # neighbours whose outcome vector holds both this behavior and the default


@dataclass(frozen=True)
class Retrieval:
    """The k nearest experiences (nearest first), the query's cluster with its proven behavior, and the
    evidence: every behavior's estimated gain from the nearest records' outcome vectors, best first."""

    neighbours: tuple[Neighbour, ...]
    cluster_id: int  # -1: the query falls in no cluster
    proven_behavior: BehaviorParameters | None  # the cluster's proven behavior; None: the default stands
    proven_gain: float  # its CLS-NR gain over the default on the cluster's validation members (points)
    margin: float = IMPROVEMENT_MARGIN  # the memory's acceptance margin: what makes a neighbour's best behavior a win
    evidence: tuple[Estimate, ...] = ()  # the rule's choice first, then best first; empty: no outcome vectors
