"""Graph wiring only: the in-process graph runner (``lilo eval --graph`` finds it through the ``lilo.graph``
entry point), regression-bag recording and bringup helpers. It may import every lilo package; none imports it."""
