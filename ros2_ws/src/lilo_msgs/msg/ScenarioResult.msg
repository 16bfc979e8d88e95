# The closed-loop result of one finished scenario (sim_bridge, at the end of each scenario).
std_msgs/Header header
string scenario_token
string scenario_type
string log_name
string planner_name
string behavior_name
string behavior_hash
float64 score                 # CLS-NR, 0-100
string[] metric_names
float64[] metric_values
uint32 iterations
uint32 fallback_ticks         # ticks driven by the brake fallback (no or invalid trajectory)
