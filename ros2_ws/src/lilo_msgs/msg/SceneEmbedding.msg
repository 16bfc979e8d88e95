# The scene encoder's embedding of one frame and its scenario-type probabilities.
std_msgs/Header header
string scenario_token
float32[] embedding
string[] class_names          # scenario types, in the order of class_probabilities
float32[] class_probabilities
string checkpoint_hash        # identifies the encoder weights that produced it
