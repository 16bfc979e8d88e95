# Which behavior planner the PDM-Closed planner drives with (reasoner or memory -> planner).
std_msgs/Header header
string name                   # preset or generated planner name
string hash                   # BehaviorParameters hash; the planner refuses a command whose parameters disagree
string parameters_json        # BehaviorParameters.to_dict() as JSON
string source                 # "default", "reasoner", "memory", "operator"
string rationale              # the reasoner's explanation (free text)
