"""ROS-free shared core of LiloDriver: state and geometry types, nuPlan map and log IO, message codecs, node runtime hosts."""
