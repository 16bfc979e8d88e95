"""The graph's messages without ROS: lilo_msgs registered into the rosbags Jazzy typestore, and codecs
between LiloDriver's core types and those messages."""
