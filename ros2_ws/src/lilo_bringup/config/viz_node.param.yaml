# viz_node (lilo_bringup): /tf (map -> base_link) and the scene as MarkerArrays for Foxglove / RViz.
viz_node:
  ros__parameters:
    use_sim_time: true
    map_radius_m: 120.0          # metres of lanes and crosswalks drawn around the scenario's first ego pose
