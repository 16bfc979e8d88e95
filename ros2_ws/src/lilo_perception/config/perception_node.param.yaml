# perception_node (lilo_perception): scene tensors + motion description every simulated frame.
perception_node:
  ros__parameters:
    use_sim_time: true
    perception_config: ""        # "" = the packaged lilo_perception/config/perception.yaml
    publish_description: true
