# A pose in the plane: position and heading as plain floats, so a decoded value is bit-identical to the
# encoded one (no quaternion round trip). Replaces geometry_msgs/Pose2D, which common_interfaces marks
# deprecated ("Deprecated as of Foxy and will potentially be removed in any following release").
float64 x        # m, map frame
float64 y        # m, map frame
float64 heading  # rad, counter-clockwise from the map's x axis
