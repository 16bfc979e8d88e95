# Named behavior planners (lilo_planner.behavior.BehaviorParameters). Fields left out take the default,
# which is PDM-Closed's upstream config (tuplan_garage pdm_closed_planner.yaml). A preset's identity is
# "<name>@<hash of its values>"; changing a value here changes the identity that memory records.
default: {}

# Larger gaps and headway, gentler acceleration, earlier emergency brake: pedestrians, pickup zones,
# dense low-speed traffic.
cautious:
  min_gap: 2.5
  headway_time: 2.0
  accel_max: 1.0
  decel_max: 3.0
  ttc_brake_time: 3.0
  emergency_brake_speed: 7.0
  target_speed_scale: 0.8

# Short gaps and headway, quick acceleration, faster target speeds: following, starting from a stop,
# high-speed roads.
assertive:
  min_gap: 0.5
  headway_time: 1.0
  accel_max: 2.5
  decel_max: 4.0
  ttc_brake_time: 1.5
  target_speed_scale: 1.1

# More lateral room: passing parked cars and obstacles, changing lanes.
wide_offsets:
  lateral_offsets: [-2.0, -1.0, 1.0, 2.0]

# Crawl: low target speeds and large gaps, for crowded pedestrian areas.
crawl:
  min_gap: 3.0
  headway_time: 2.0
  accel_max: 1.0
  ttc_brake_time: 3.0
  emergency_brake_speed: 8.0
  target_speed_scale: 0.6
