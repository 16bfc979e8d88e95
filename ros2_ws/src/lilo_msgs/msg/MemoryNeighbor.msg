# One stored experience close to the current scene, complete: the reasoner rebuilds from it exactly what a
# direct memory look-up gives (lilo_memory.retrieval.Neighbour).
string experience_id
string scenario_token
string scenario_type
float32 distance              # cosine distance 1 - cos(z, z_i)
int32 cluster_id              # -1: noise
string behavior_name          # the behavior that scored best on it (a preset or a generated planner)
string behavior_hash          # its BehaviorParameters hash; a neighbour whose parameters disagree is refused
string behavior_parameters_json  # its BehaviorParameters.to_dict() as JSON
float64 score                 # closed-loop score (CLS-NR, 0-100) it reached with that behavior; NaN: none simulated
float64 default_score         # CLS-NR with the default behavior; NaN: not simulated
string description            # the motion description stored with it (the reasoner's few-shot example)
