from lilo_memory.grid import load_grid
from lilo_memory.library import behavior_library
from lilo_planner.behavior import get_preset, load_presets


def test_the_library_is_the_grid_then_the_new_presets_each_behavior_once():
    grid = load_grid('small')
    library = behavior_library(grid)
    hashes = [b.value_hash for b in library]
    assert library[: len(grid)] == grid.candidates
    assert library[0].value_hash == get_preset('default').value_hash
    assert len(set(hashes)) == len(hashes)
    assert {p.value_hash for p in load_presets().values()} <= set(hashes)
    assert behavior_library('small') == library
