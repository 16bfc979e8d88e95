# reasoner_node (lilo_reasoner): the 15 s behavior decision from the motion description and the memory retrieval.
reasoner_node:
  ros__parameters:
    use_sim_time: true
    backend: "llama_cpp"         # llama_cpp, openai or memory_vote (the "without LLM" ablation)
    model: "gemma3-270m"         # packaged model (gemma3-270m, smollm2) or a GGUF path; measured: docs/reasoner.md
    n_threads: 1                 # llama.cpp threads (niced 10, passive OpenMP waits; 1 leaves a core to the planner)
    order: "choice_first"        # or "reasoning_first" (chain of thought before the choice)
    deadline_s: 1.0              # later answers fall back to the memory vote
    rationale_s: 2.0             # choice_first: the rationale may take this long after the choice (it drives already)
    nice: 10                     # niceness of the inference thread: the 10 Hz planner keeps its priority (lockstep: 0)
    period_s: 15.0               # sim seconds between decisions (and one at scenario start)
    openai_url: "http://127.0.0.1:8080"
    blocking: false              # true: decide inside the callback (reproducible timing on the lockstep host)
