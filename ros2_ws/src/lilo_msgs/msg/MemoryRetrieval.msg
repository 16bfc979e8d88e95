# What the memory knows about the current scene (memory -> reasoner).
std_msgs/Header header
string scenario_token
MemoryNeighbor[] neighbors    # nearest first
int32 cluster_id              # the scene's archetype, -1 when none
BehaviorCommand proven_behavior  # the cluster's best behavior (empty name when none)
float64 proven_gain           # its CLS-NR gain over the default on the cluster's validation members (points)
float64 improvement_margin    # the memory's margin: CLS-NR points a neighbour's best behavior must beat the default by to be its win
BehaviorCommand[] evidence_behaviors  # the evidence: every scored behavior, best estimated gain over the default first
float64[] evidence_gains      # each one's estimated CLS-NR gain over the default near this scene (points)
float64[] evidence_observed   # the neighbours' weighted mean gain before shrinkage (NaN: no neighbour measured it)
int32[] evidence_support      # neighbours whose outcome vector holds it and the default
