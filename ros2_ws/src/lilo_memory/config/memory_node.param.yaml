# memory_node (lilo_memory): retrieval for every scene embedding; add-experience and evolve services.
memory_node:
  ros__parameters:
    use_sim_time: true
    memory: "data/memory.db"     # made by `lilo memory init --encoder CKPT --out FILE`
    data_dir: "data/demo"        # dataset folder holding the logs of the stored experiences (evolve)
    k: 8                         # neighbours per retrieval
    grid: "default"              # packaged grid (default, small) or a grid YAML file
    halving: true                # successive halving instead of the full grid
    workers: 2                   # evolve simulation processes
    refresh_period_s: 1.0        # steady period to pick up committed evolves
