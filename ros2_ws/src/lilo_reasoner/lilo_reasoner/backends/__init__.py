"""LLM backends behind one interface (:class:`lilo_reasoner.backends.base.Backend`); memory_vote needs none."""
