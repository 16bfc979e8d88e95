"""The import direction of DESIGN.md, enforced on every module of every lilo package (as the rclpy rule is).

``ALLOWED`` lists, per package, the lilo packages it may import at module level; ``LAZY`` the ones it may
import only inside a function (``import`` statements there, or ``importlib.import_module('pkg...')`` with a
literal name), because they are optional where it runs (lilo_scenarios is never installed on a vehicle).
lilo_bringup sits on top: it may import everything and nothing imports it (``lilo eval --graph`` finds it
through the ``lilo.graph`` entry point).
"""

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / 'ros2_ws' / 'src'

ALLOWED = {
    'lilo_common': set(),
    'lilo_planner': {'lilo_common'},
    'lilo_perception': {'lilo_common'},
    'lilo_scenarios': {'lilo_common'},
    'lilo_encoder': {'lilo_perception', 'lilo_common'},
    'lilo_sim_bridge': {'lilo_common', 'lilo_planner'},
    'lilo_memory': {'lilo_encoder', 'lilo_perception', 'lilo_planner', 'lilo_sim_bridge', 'lilo_common'},
    'lilo_reasoner': {
        'lilo_memory',
        'lilo_encoder',
        'lilo_perception',
        'lilo_planner',
        'lilo_sim_bridge',
        'lilo_common',
    },
}
ALLOWED['lilo_bringup'] = set(ALLOWED)
LAZY = {'lilo_sim_bridge': {'lilo_scenarios'}}


def lilo_imports(path: Path) -> list[tuple[int, str, bool]]:
    """(line, imported lilo package, at module level) for every import of a ``lilo_*`` package in ``path``."""
    tree = ast.parse(path.read_text(), str(path))
    top = {id(n) for n in tree.body}
    # imports nested in a module-level if/try are still module-level
    for node in tree.body:
        if isinstance(node, (ast.If, ast.Try)):
            top |= {id(n) for n in ast.walk(node)}
    found = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module]
        elif (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == 'import_module'
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            names = [node.args[0].value]
        for name in names:
            root = name.split('.')[0]
            if root.startswith('lilo_'):
                found.append((node.lineno, root, id(node) in top))
    return found


def package_modules():
    for pkg_dir in sorted(SRC.glob('lilo_*')):
        code = pkg_dir / pkg_dir.name
        if not code.is_dir():
            continue
        for path in sorted(code.rglob('*.py')):
            if '__pycache__' not in path.parts:
                yield pkg_dir.name, path


def test_every_package_is_in_the_table():
    packages = {p.name for p in SRC.glob('lilo_*') if (p / p.name).is_dir()}
    assert packages == set(ALLOWED), 'add the new package to ALLOWED (and to DESIGN.md / docs/architecture.md)'


def test_imports_point_the_way_design_md_says():
    offenders = []
    for pkg, path in package_modules():
        for line, target, at_top in lilo_imports(path):
            if target == pkg:
                continue
            if target in ALLOWED[pkg] or (not at_top and target in LAZY.get(pkg, set())):
                continue
            where = 'module level' if at_top else 'in a function'
            offenders.append(f'{path.relative_to(REPO)}:{line} imports {target} ({where})')
    assert not offenders, "imports against DESIGN.md's direction: " + '; '.join(offenders)


def test_nothing_outside_bringup_names_it():
    # Not even lazily: the evaluation finds the graph runner through an entry point.
    offenders = [
        f'{path.relative_to(REPO)}:{line}'
        for pkg, path in package_modules()
        if pkg != 'lilo_bringup'
        for line, target, _ in lilo_imports(path)
        if target == 'lilo_bringup'
    ]
    assert not offenders


@pytest.mark.parametrize(
    ('source', 'expected'),
    [
        ('from lilo_planner.idm import x\n', [(1, 'lilo_planner', True)]),
        ('import os\ntry:\n    import lilo_memory.bank\nexcept ImportError:\n    pass\n', [(3, 'lilo_memory', True)]),
        (
            'import importlib\ndef f():\n    from lilo_scenarios import render\n'
            "    return importlib.import_module('lilo_bringup.graph_runner')\n",
            [(3, 'lilo_scenarios', False), (4, 'lilo_bringup', False)],
        ),
        ('from . import sibling\nimport numpy\n', []),
    ],
)
def test_the_rule_sees_every_kind_of_import(tmp_path, source, expected):
    path = tmp_path / 'module.py'
    path.write_text(source)
    assert sorted(lilo_imports(path)) == expected
