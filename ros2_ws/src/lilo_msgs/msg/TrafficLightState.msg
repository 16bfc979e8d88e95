# The signal that governs one lane connector (nuPlan TrafficLightStatusType).
uint8 GREEN=0
uint8 YELLOW=1
uint8 RED=2
uint8 UNKNOWN=3

string lane_connector_id      # map fid of the lane connector
uint8 status
