# One reasoner decision with its record (reasoner -> logs, bags, dashboards). The command itself also goes to
# the planner on /lilo/behavior_command; this message says who decided it, how fast and from which prompt.
std_msgs/Header header
string scenario_token
BehaviorCommand command       # the chosen behavior, source "reasoner" (or "memory" for a fallback), rationale
string candidate_id           # the letter the model chose among the prompt's candidates
string backend                # llama_cpp, openai or memory_vote
string model                  # the GGUF file or server model ("" for memory_vote)
float64 latency_ms            # until the behavior was known
float64 total_ms              # until the whole answer (rationale included) was in
int32 prompt_tokens
int32 completion_tokens
string prompt_hash            # first 12 hex digits of SHA-256 of the prompt text
string fallback               # "" or why memory_vote stood in: model_missing, timeout, crash, invalid_answer, busy
string fallback_detail
