# The mission of the running scenario (latched): route roadblocks in driving order and the goal pose.
std_msgs/Header header        # stamp: the scenario's first iteration
string scenario_token
string scenario_type
string log_name
string[] roadblock_ids
bool has_mission_goal
PlanarPose mission_goal       # rear axle, map frame; meaningful only when has_mission_goal
uint32 num_iterations         # iterations the simulator will run for this scenario
