# A graph node says it is ready (latched, the last one per node): once its subscriptions exist and its models
# are loaded (scenario_token empty), and again for each scenario once it has what that scenario needs (map,
# route, the planner initialised and its compiled kernels warm). sim_bridge starts a scenario's first
# iteration only when every node it waits for has acknowledged the scenario this way.
builtin_interfaces/Time stamp   # up: the system clock (sim time has no value yet); a scenario: the node's clock
string node                     # the node's ROS name, e.g. planner_node
string scenario_token           # the scenario acknowledged; empty: the node is up
float64 warmup_s                # steady seconds spent warming up (kernels compiled, caches built)
string detail                   # what was done, for the log
