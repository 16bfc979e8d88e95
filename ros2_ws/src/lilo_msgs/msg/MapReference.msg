# Which map the running scenario uses (latched). Nodes open the map themselves: a map is far too large for a
# message, and every node reads the same GeoPackage through lilo_common's MapAPI.
std_msgs/Header header
string scenario_token
string map_root               # the nuPlan maps root folder (holds nuplan-maps-v1.0.json)
string map_name               # e.g. "us-nv-las-vegas-strip"
