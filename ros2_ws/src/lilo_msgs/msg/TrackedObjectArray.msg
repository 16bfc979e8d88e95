# Every tracked object of one frame.
std_msgs/Header header        # stamp: the frame's log time; frame_id: "map"
TrackedObject[] objects
