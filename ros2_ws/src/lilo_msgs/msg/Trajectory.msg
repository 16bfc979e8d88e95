# The planner's trajectory: rear-axle states at 0.1 s steps covering at least 8 s, first point = now.
std_msgs/Header header        # stamp: the ego state it was planned from; frame_id: "map"
string planner_name
string behavior_name
string behavior_hash
TrajectoryPoint[] points
