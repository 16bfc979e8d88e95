# The traffic-light states of one frame, one entry per lane connector with a known signal.
std_msgs/Header header
TrafficLightState[] states
