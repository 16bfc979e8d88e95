# The default planner-generation grid: the paper's (lo, s0, a_m, b, th) plus IDM headway and the speed-limit
# scale. The full product has 2*3*3*2*3*2*3 = 648 behaviors; `sample` draws a seeded subset of it, and the
# default behavior is always added as candidate 0, so one cluster is evolved with `sample + 1` candidates.
axes:
  lateral_offsets: [[-1.0, 1.0], [-2.0, -1.0, 1.0, 2.0]]   # lo [m]
  min_gap: [0.5, 1.0, 2.5]                                # s0 [m]
  accel_max: [1.0, 1.5, 2.5]                              # a_m [m/s^2]
  decel_max: [3.0, 5.0]                                   # b [m/s^2]
  ttc_brake_time: [1.0, 2.0, 3.0]                         # th [s]
  headway_time: [1.0, 1.5]                                # T [s]
  target_speed_scale: [0.8, 1.0, 1.15]                    # v0 scale on the lane speed limit
sample: 23
seed: 0
