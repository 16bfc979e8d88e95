# The textual motion description of one frame, for the reasoner's prompt.
std_msgs/Header header
string scenario_token
string text
