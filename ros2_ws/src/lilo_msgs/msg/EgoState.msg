# The full ego state at the rear axle, as the simulator and PDM-Closed use it (lilo_common.state.EgoState).
# nav_msgs/Odometry on /lilo/ego/odometry carries the same pose and twist for ROS tools; this message adds
# what Odometry has no slot for (accelerations, steering) and keeps the heading exact (no quaternion).
std_msgs/Header header        # stamp: the scenario's log time; frame_id: "map"
float64 x                     # m, map frame
float64 y                     # m, map frame
float64 heading               # rad, map frame
float64 velocity_x            # m/s, body frame
float64 velocity_y            # m/s, body frame
float64 acceleration_x        # m/s^2, body frame
float64 acceleration_y        # m/s^2, body frame
float64 steering_angle        # rad
float64 steering_rate         # rad/s
float64 angular_velocity      # rad/s
float64 angular_acceleration  # rad/s^2
