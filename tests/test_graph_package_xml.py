"""Every package.xml declares what its package imports, so that ``rosdep install --from-paths ros2_ws/src``
installs it on a ROS 2 Jazzy machine: other lilo packages, ROS packages, and every third-party Python
library either as a rosdep key that exists (rosdistro's rosdep/python.yaml, Ubuntu noble) or as part of the
pip part, which requirements.txt pins and docs/deploy.md installs."""

import ast
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

from lilo_common.runtime import topics

REPO = Path(__file__).resolve().parents[1]
SRC = REPO / 'ros2_ws' / 'src'
PYTHON_PACKAGES = sorted(p.name for p in SRC.glob('lilo_*') if (p / 'setup.py').is_file())

#: import name -> rosdep key (each checked to exist for Ubuntu noble in rosdistro's rosdep/python.yaml or
#: base.yaml; rclpy & co. are ROS packages of the Jazzy distribution).
ROSDEP = {
    'numpy': 'python3-numpy',
    'yaml': 'python3-yaml',
    'scipy': 'python3-scipy',
    'shapely': 'python3-shapely',
    'sklearn': 'python3-sklearn',
    'matplotlib': 'python3-matplotlib',
    'tqdm': 'python3-tqdm',
    'pyproj': 'python3-pyproj',
    'rclpy': 'rclpy',
    'rcl_interfaces': 'rcl_interfaces',
    'ament_index_python': 'ament_index_python',
}
#: import name -> pip distribution: no Ubuntu package at the version the code needs (torch and numba pinned
#: with numpy 2; rosbags is pip-only), installed from requirements.txt as docs/deploy.md says.
PIP = {
    'torch': 'torch',
    'numba': 'numba',
    'rosbags': 'rosbags',
    'ray': 'ray',
    'threadpoolctl': 'threadpoolctl',
    'llama_cpp': 'llama-cpp-python',
    'faiss': 'faiss-cpu',
}
#: lilo packages imported only lazily where they are optional (never on a vehicle): the evaluation report's
#: renderer, and the experiments' split generation.
OPTIONAL = {'lilo_sim_bridge': {'lilo_scenarios'}, 'lilo_bringup': {'lilo_scenarios'}}


def manifest(pkg: str):
    return parse_package(str(SRC / pkg / 'package.xml'))


def exec_depends(pkg: str) -> set[str]:
    return {d.name for d in manifest(pkg).exec_depends}


def imported_roots(pkg: str) -> dict[str, Path]:
    """Top-level module name -> one file that imports it, over every module of the package."""
    found = {}
    for path in sorted((SRC / pkg / pkg).rglob('*.py')):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                names = [node.module]
            else:
                continue
            for name in names:
                found.setdefault(name.split('.')[0], path)
    return found


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_every_import_is_a_declared_dependency(pkg):
    declared = exec_depends(pkg)
    missing = []
    for root, path in imported_roots(pkg).items():
        if root in sys.stdlib_module_names or root == '__future__' or root == pkg:
            continue
        where = path.relative_to(REPO)
        if root.startswith('lilo_'):
            if root not in declared and root not in OPTIONAL.get(pkg, set()):
                missing.append(f'{root} ({where})')
        elif root in ROSDEP:
            if ROSDEP[root] not in declared:
                missing.append(f'{ROSDEP[root]} ({where})')
        elif root not in PIP:
            missing.append(f'{root}: no rosdep key or pip entry known ({where}); add it to ROSDEP or PIP here')
    assert not missing, f'{pkg}/package.xml lacks: ' + ', '.join(missing)


@pytest.mark.parametrize('pkg', PYTHON_PACKAGES)
def test_manifest_is_valid_format_3_ament_python(pkg):
    m = manifest(pkg)
    assert m.package_format == 3 and m.name == pkg
    assert m.get_build_type() == 'ament_python'
    assert 'python3-pytest' in {d.name for d in m.test_depends}


def test_lilo_common_depends_on_every_interface_package_of_the_contract():
    used = {t.msgtype.split('/')[0] for t in topics.TOPICS} | {s.srvtype.split('/')[0] for s in topics.SERVICES}
    assert used - exec_depends('lilo_common') == set()


def test_the_pip_part_is_pinned_and_documented():
    pins = {
        line.split('==')[0].lower()
        for line in (REPO / 'requirements.txt').read_text().splitlines()
        if '==' in line and not line.startswith('#')
    }
    deploy = (REPO / 'docs' / 'deploy.md').read_text()
    for dist in PIP.values():
        assert dist in pins or dist in (REPO / 'Makefile').read_text(), dist
        assert dist in deploy, f'docs/deploy.md does not say how {dist} is installed'
    for key in set(ROSDEP.values()) - {'rclpy', 'rcl_interfaces', 'ament_index_python'}:
        assert key in deploy or 'rosdep install' in deploy


def test_the_check_notices_a_missing_dependency(tmp_path, monkeypatch):
    pkg = tmp_path / 'lilo_probe'
    (pkg / 'lilo_probe').mkdir(parents=True)
    (pkg / 'lilo_probe' / 'core.py').write_text('import numpy\nimport torch\nfrom lilo_planner import idm\n')
    (pkg / 'package.xml').write_text(
        (SRC / 'lilo_perception' / 'package.xml')
        .read_text()
        .replace('lilo_perception', 'lilo_probe')
        .replace('<exec_depend>python3-numpy</exec_depend>', '')
    )
    monkeypatch.setattr(sys.modules[__name__], 'SRC', tmp_path)
    monkeypatch.setattr(sys.modules[__name__], 'REPO', tmp_path)
    with pytest.raises(AssertionError) as info:
        test_every_import_is_a_declared_dependency('lilo_probe')
    assert 'python3-numpy' in str(info.value) and 'lilo_planner' in str(info.value)
    assert 'torch' not in str(info.value)
