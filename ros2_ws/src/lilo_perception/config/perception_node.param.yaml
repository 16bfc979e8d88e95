# perception_node (lilo_perception): scene tensors + motion description every simulated frame.
perception_node:
  ros__parameters:
    use_sim_time: true
    perception_config: ""        # "" = the defaults of lilo_perception.config.PerceptionConfig
    publish_description: true
