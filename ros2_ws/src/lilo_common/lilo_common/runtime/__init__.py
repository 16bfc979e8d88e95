"""The node runtime: the host interface nodes are written against, the lockstep and rclpy hosts, the
graph's topic contract, bag recording and replay."""
