"""Only lilo_common/runtime/rclpy_host.py and the *_node.py mains may import rclpy (and only lazily)."""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from lilo_bringup.nodes import NODES, RECORDER, SIM_BRIDGE

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / 'ros2_ws' / 'src'
ALLOWED_HOST = SRC / 'lilo_common' / 'lilo_common' / 'runtime' / 'rclpy_host.py'


def rclpy_imports(path: Path) -> list[tuple[int, bool]]:
    """(line, at module level) of every import of rclpy or its submodules."""
    tree = ast.parse(path.read_text(), str(path))
    top = {id(n) for n in tree.body}
    found = []
    for node in ast.walk(tree):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            names = [node.module]
        if any(n == 'rclpy' or n.startswith('rclpy.') for n in names):
            found.append((node.lineno, id(node) in top))
    return found


def python_files():
    for root in (SRC, REPO / 'tests', REPO / 'benchmarks', REPO / 'scripts'):
        for path in sorted(root.rglob('*.py')):
            if not any(part in ('build', 'install', 'log', '__pycache__') for part in path.parts):
                yield path


def test_rclpy_is_imported_only_by_the_host_and_node_mains():
    offenders = []
    for path in python_files():
        imports = rclpy_imports(path)
        if not imports:
            continue
        if path == ALLOWED_HOST or path.name.endswith('_node.py'):
            offenders += [f'{path.relative_to(REPO)}:{line} (module level)' for line, top in imports if top]
        elif path != Path(__file__).resolve():
            offenders += [f'{path.relative_to(REPO)}:{line}' for line, _ in imports]
    assert not offenders, 'rclpy imported outside the rclpy host / node mains: ' + ', '.join(offenders)


def test_the_rule_detects_an_import(tmp_path):
    bad = tmp_path / 'core.py'
    bad.write_text('import os\nfrom rclpy.node import Node\n\ndef f():\n    import rclpy\n')
    assert rclpy_imports(bad) == [(2, True), (5, False)]


def test_node_mains_explain_the_lockstep_way_without_ros():
    # rclpy is in the venv now (the Jazzy wheels): hide it, as on a machine without ROS.
    code = 'import sys; sys.modules["rclpy"] = None; from lilo_planner.planner_node import main; sys.exit(main([]))'
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert 'rclpy is not importable' in proc.stderr and 'bringup.sh --inprocess' in proc.stderr


@pytest.mark.parametrize('module', [n.module for n in (SIM_BRIDGE, *NODES, RECORDER)])
def test_python_dash_m_runs_every_node_main(module):
    # `python -m <module>` runs the node's main (rclpy hidden: the main then explains the way out, exit 2)
    code = f'import runpy, sys; sys.modules["rclpy"] = None; runpy.run_module({module!r}, run_name="__main__")'
    proc = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert 'rclpy is not importable' in proc.stderr
