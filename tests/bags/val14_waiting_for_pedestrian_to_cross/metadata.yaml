rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 14900000010
  files:
  - duration:
      nanoseconds: 14900000010
    message_count: 1577
    path: val14_waiting_for_pedestrian_to_cross.mcap
    starting_time:
      nanoseconds_since_epoch: 1626767768500000000
  message_count: 1577
  relative_file_paths:
  - val14_waiting_for_pedestrian_to_cross.mcap
  ros_distro: jazzy
  starting_time:
    nanoseconds_since_epoch: 1626767768500000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 10
    topic_metadata:
      name: /lilo/graph/ready
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/NodeReady
      type_description_hash: 
        RIHS01_aea1d582bd2ce4e7438f1ab05fd6e434998b236ace1cbf14344755df0f384e6d
  - message_count: 150
    topic_metadata:
      name: /clock
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: best_effort
      serialization_format: cdr
      type: rosgraph_msgs/msg/Clock
      type_description_hash: 
        RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564
  - message_count: 1
    topic_metadata:
      name: /lilo/map
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/MapReference
      type_description_hash: 
        RIHS01_46b7244f8af475f19806fe6a48ef66ca736636efff00b30748aee1b2eb902440
  - message_count: 1
    topic_metadata:
      name: /lilo/route
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/Route
      type_description_hash: 
        RIHS01_db7be4c4d8186bf08ef36cc382d77c215d2774d4f3109c8820b8c22151a1f450
  - message_count: 170
    topic_metadata:
      name: /lilo/ego/state
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 50
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/EgoState
      type_description_hash: 
        RIHS01_52d0dd6c2b73f54688eb6996d46bccdc3a5257071490af5c7cc744ef9bf22879
  - message_count: 170
    topic_metadata:
      name: /lilo/tracked_objects
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 50
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/TrackedObjectArray
      type_description_hash: 
        RIHS01_88ca3be39eb0df341ad2d03431f9c0b56bb43d093eecc168b6bd4cba56f071e3
  - message_count: 170
    topic_metadata:
      name: /lilo/traffic_lights
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 50
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/TrafficLightStateArray
      type_description_hash: 
        RIHS01_f0f4fcc070bae92fd02f2bc3112516da78f73381c192f4f97a951ee76fcb9c28
  - message_count: 2
    topic_metadata:
      name: /lilo/planner/active_behavior
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/BehaviorCommand
      type_description_hash: 
        RIHS01_0ff4823aa9b67e9d5f4fa4a3c9ce448ec2e4bd430a11d609d43643aab0766339
  - message_count: 150
    topic_metadata:
      name: /lilo/ego/odometry
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 50
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: nav_msgs/msg/Odometry
      type_description_hash: 
        RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0
  - message_count: 150
    topic_metadata:
      name: /lilo/perception/motion_description
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 50
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/MotionDescription
      type_description_hash: 
        RIHS01_33b2a3ed3d01274e932fff95eca378dbddaa84cc60c539dd05e15aeabaac36b1
  - message_count: 150
    topic_metadata:
      name: /lilo/encoder/embedding
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 50
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/SceneEmbedding
      type_description_hash: 
        RIHS01_0d5cf538f7c546c5842a710a3f5c2faa46763ed1de7c4ba786d96806f20717fe
  - message_count: 150
    topic_metadata:
      name: /lilo/memory/retrieval
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 50
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/MemoryRetrieval
      type_description_hash: 
        RIHS01_85e1037d1c19bbb0f44490b94daa11d1a3b38180f4612bffa1c23084b0c7a1c8
  - message_count: 1
    topic_metadata:
      name: /lilo/behavior_command
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/BehaviorCommand
      type_description_hash: 
        RIHS01_0ff4823aa9b67e9d5f4fa4a3c9ce448ec2e4bd430a11d609d43643aab0766339
  - message_count: 1
    topic_metadata:
      name: /lilo/reasoner/decision
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/ReasonerDecision
      type_description_hash: 
        RIHS01_bbf85cd0abfa88250c4d4cbfdbbc9b9bf98aab7cbfa76dc0fe97b446f482f386
  - message_count: 150
    topic_metadata:
      name: /lilo/planner/trajectory
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 50
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/Trajectory
      type_description_hash: 
        RIHS01_976b18ae49584344bf0b7998d631e1faac3981d9bb8b19fe9bcfbe4ffe44a120
  - message_count: 150
    topic_metadata:
      name: /lilo/planner/proposals
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 1
        durability: volatile
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: visualization_msgs/msg/MarkerArray
      type_description_hash: 
        RIHS01_86cb8800b6fb05b5eff1abd7a56f62a5641d3ae9a1c29e78e67e704f1d067dcf
  - message_count: 1
    topic_metadata:
      name: /lilo/scenario_result
      offered_qos_profiles:
      - avoid_ros_namespace_conventions: false
        deadline:
          nsec: 0
          sec: 0
        depth: 100
        durability: transient_local
        history: keep_last
        lifespan:
          nsec: 0
          sec: 0
        liveliness: automatic
        liveliness_lease_duration:
          nsec: 0
          sec: 0
        reliability: reliable
      serialization_format: cdr
      type: lilo_msgs/msg/ScenarioResult
      type_description_hash: 
        RIHS01_b7c9c888d92a44bbb1d933e8f2ce9904c20c4b79439145bfa4dfde771931694c
  version: 9
