# planner_node (lilo_planner): PDM-Closed on sim time; behavior from /lilo/behavior_command.
planner_node:
  ros__parameters:
    use_sim_time: true
    variant: "pdm_closed"        # or "pdm_closed_faithful" (upstream quirks kept)
    rate_hz: 10.0                # the simulator's 0.1 s tick
    behavior: "default"          # preset name (lilo_planner/presets.yaml) or a YAML/JSON parameters file
    publish_proposals: true
    decision_period_s: 0.0       # > 0 (lockstep: the reasoner's period_s): each decision frame waits for its decision
