"""`lilo` sub-commands contributed by lilo_sim_bridge (registered through the ``lilo.commands`` entry points)."""
