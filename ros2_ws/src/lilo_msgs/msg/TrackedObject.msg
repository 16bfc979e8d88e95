# One tracked object (agent or static object) of a frame; box centred, velocity in the map frame.
uint8 VEHICLE=0
uint8 PEDESTRIAN=1
uint8 BICYCLE=2
uint8 TRAFFIC_CONE=3
uint8 BARRIER=4
uint8 CZONE_SIGN=5
uint8 GENERIC_OBJECT=6

string track_id               # stable across frames (nuPlan track token)
string token                  # this frame's detection (nuPlan lidar_box token)
uint8 type                    # one of the constants above (nuPlan TrackedObjectType)
PlanarPose pose               # box centre x, y (m) and heading (rad), map frame
geometry_msgs/Vector3 size    # length (x), width (y), height (z), m
geometry_msgs/Vector3 velocity  # m/s, map frame (z unused)
