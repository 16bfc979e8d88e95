# recorder_node (lilo_bringup): every graph topic over the middleware into a rosbag2 (bringup --record BAG).
recorder_node:
  ros__parameters:
    use_sim_time: false          # the bag's timeline comes from the /clock messages it records, not the node clock
    bag: ""                      # set by bringup: -p bag:=FOLDER
    exclude_topics: "/lilo/perception/scene_tensors"   # most of a bag's size; bringup --record-tensors keeps them
