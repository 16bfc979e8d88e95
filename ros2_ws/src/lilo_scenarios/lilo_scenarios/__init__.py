"""The synthetic nuPlan-format benchmark: procedural towns, one situation per challenge scenario type,
microscopic traffic with a careful expert, written as nuPlan log databases and GeoPackage maps.

Entry points: :func:`lilo_scenarios.generate.generate_split` (``lilo data generate``) and
:func:`lilo_scenarios.render.render_scenario` (``lilo data render``). See docs/benchmark.md.
"""
