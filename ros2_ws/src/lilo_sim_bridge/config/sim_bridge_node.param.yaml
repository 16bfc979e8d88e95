# sim_bridge_node (lilo_sim_bridge): the closed-loop simulator and the graph's clock source.
# It publishes /clock itself, so it runs on steady (wall) time: use_sim_time must stay false.
sim_bridge_node:
  ros__parameters:
    use_sim_time: false
    data_dir: ""                 # dataset folder; set it (--ros-args -p data_dir:=DIR or bringup --data)
    split: "val14"               # split name, or the folder of its .db logs
    maps_root: ""                # "" = <data_dir>/maps
    per_type: 1                  # scenarios per type; 0 = all
    scenario_types: ""           # comma-separated; "" = all
    scenario_tokens: ""          # comma-separated; "" = all
    max_iterations: 0            # 0 = whole scenarios (nuPlan: 150 ticks)
    poll_period_s: 0.01          # how often the bridge checks for the planner's trajectory
    trajectory_timeout_s: 2.0    # brake when the planner has not answered within this time
    wait_for_nodes: "planner_node"  # up, and acknowledging each scenario, before it starts (bringup sets all)
    min_subscriptions: 1         # matched subscriptions per frame-stream topic before the first scenario
    wait_for_recorder: false     # true: every topic also needs the bag recorder's subscription
    ready_timeout_s: 120.0       # a cold start compiles the planner's kernels (about 6 s) and loads torch
    result_ack_timeout_s: 10.0   # wait this long for the last scenario result to be acknowledged
    auto_advance: true           # else call /lilo/sim_bridge/next_scenario (std_srvs/Trigger)
    shutdown_when_done: true
    output_dir: ""               # "" = do not write per-scenario metric files
