# The scene context of one frame in the ego frame (perception -> encoder).
std_msgs/Header header        # stamp: the frame's log time; frame_id: "ego" (rear axle)
string scenario_token
Tensor[] tensors
