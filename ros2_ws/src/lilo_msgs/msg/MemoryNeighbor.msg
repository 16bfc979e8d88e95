# One stored experience close to the current scene.
string experience_id
string scenario_token
string scenario_type
float32 distance              # cosine distance 1 - cos(z, z_i)
int32 cluster_id              # -1: noise
string behavior_name
string behavior_hash
float64 score                 # closed-loop score (CLS-NR, 0-100) it reached with that behavior
