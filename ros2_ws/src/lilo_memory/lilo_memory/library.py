"""The shared behavior library: every behavior the memory may prove, prescribe or score a scenario under.

It is the search grid (the default behavior first) followed by the packaged presets that are not already in
it, deduplicated by value hash. One definition serves every consumer: the records' outcome vectors, the
evidence a decision weighs, the best fixed behavior chosen on the learning splits, and the per-scenario
oracle that bounds any chooser. A behavior is identified by its value hash, so a preset whose values equal
a grid candidate counts once, under the grid's name.
"""

from __future__ import annotations

from lilo_memory.grid import Grid, load_grid
from lilo_planner.behavior import BehaviorParameters, load_presets


def behavior_library(grid: Grid | str | None = None) -> tuple[BehaviorParameters, ...]:
    """The grid's candidates (default first), then every packaged preset whose values are new."""
    grid = grid if isinstance(grid, Grid) else load_grid(grid)
    library = list(grid.candidates)
    seen = {b.value_hash for b in library}
    for preset in load_presets().values():
        if preset.value_hash not in seen:
            seen.add(preset.value_hash)
            library.append(preset)
    return tuple(library)
