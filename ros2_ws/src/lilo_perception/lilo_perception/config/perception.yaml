# Scene-tensor shapes and query radius (LiloDriver stage 1). Defaults are the paper's shapes:
# M_R 40x50x7, M_C 5x30x3, M_L 10x50x3, H NxTxk with N = 20 agents over T = 21 steps (2 s at 10 Hz + now).
radius_m: 80.0              # map query radius r around the ego rear axle [m]
max_lanes: 40               # M_R rows: lanes and lane connectors, nearest first
lane_points: 50             # waypoints per lane, interpolated along the part inside the radius
max_crosswalks: 5           # M_C rows
crosswalk_points: 30        # points along each crosswalk outline
max_route_lanes: 10         # M_L rows: lanes and connectors of the route roadblocks
route_lane_points: 50
max_agents: 20              # H rows: vehicles, pedestrians, bicycles, nearest first
history_steps: 21           # H columns: past steps incl. the current one (0.1 s apart)
dense_spacing_m: 1.0        # arc-length spacing of the per-map centerline cache used for clipping
# Motion description
lead_lateral_m: 1.8         # an agent within this lateral offset of the ego path counts as in-lane
lead_range_m: 60.0          # farthest lead agent mentioned
nearby_range_m: 30.0        # agents within this distance are listed
max_nearby: 6               # at most this many listed
crosswalk_near_m: 3.0       # a pedestrian within this distance of a crosswalk is "at a crosswalk"
light_range_m: 60.0         # traffic lights on the route ahead within this distance are mentioned
