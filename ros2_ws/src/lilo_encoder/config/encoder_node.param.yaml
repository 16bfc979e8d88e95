# encoder_node (lilo_encoder): scene embedding + class probabilities for every scene-tensor message.
encoder_node:
  ros__parameters:
    use_sim_time: true
    checkpoint: ""               # "" = the packaged lilo_encoder/checkpoints/scene_encoder_common.pt
    threads: 1
