"""colcon (colcon-core + colcon-ros from PyPI) builds the ament_python packages on a ROS-less machine,
installs each node's console script where ``ros2 run`` looks for it (lib/<pkg>/<exe>) for every node of
lilo_bringup/nodes.py whose package is in the workspace, and writes the install/setup.bash that
docker/entrypoint.sh sources (colcon-bash, pinned in requirements.txt)."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from lilo_bringup.nodes import NODES as GRAPH_NODES
from lilo_bringup.nodes import SIM_BRIDGE

REPO = Path(__file__).resolve().parents[1]
COLCON = Path(sys.executable).with_name('colcon')
NODES = [(n.package, n.executable) for n in (SIM_BRIDGE, *GRAPH_NODES) if n.available]


@pytest.mark.skipif(not COLCON.exists(), reason='colcon is not installed in this environment')
def test_colcon_build_installs_every_node_script(tmp_path):
    # Build from a copy so that setup.py's build folders never land in the repository tree.
    src = tmp_path / 'src'
    shutil.copytree(
        REPO / 'ros2_ws' / 'src',
        src,
        ignore=shutil.ignore_patterns('build', 'install', 'log', '__pycache__', '*.egg-info', '*.pt'),
    )
    env = {**os.environ, 'PYTHONDONTWRITEBYTECODE': '1'}
    proc = subprocess.run(
        # lilo_msgs (ament_cmake + rosidl) needs ROS; the PyPI colcon has no --packages-skip, so list the rest.
        [
            str(COLCON),
            '--log-base',
            str(tmp_path / 'log'),
            'build',
            '--paths',
            *sorted(str(p) for p in src.glob('lilo_*') if (p / 'setup.py').is_file()),
            '--build-base',
            str(tmp_path / 'build'),
            '--install-base',
            str(tmp_path / 'install'),
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    install = tmp_path / 'install'
    entrypoint = (REPO / 'docker' / 'entrypoint.sh').read_text()
    assert 'install/setup.bash' in entrypoint and (install / 'setup.bash').is_file()
    assert len(NODES) >= 5  # sim_bridge, perception, encoder, planner, viz (+ memory, reasoner when merged)
    for pkg, exe in NODES:
        script = install / pkg / 'lib' / pkg / exe
        assert script.is_file() and os.access(script, os.X_OK), f'{script} missing'
        assert (install / pkg / 'share' / pkg / 'config' / f'{exe}.param.yaml').is_file()
        assert (install / pkg / 'share' / 'ament_index' / 'resource_index' / 'packages' / pkg).is_file()
    # `source install/setup.bash` puts the `lilo` command line on PATH (colcon's hook for install/<pkg>/bin).
    which = subprocess.run(
        ['bash', '-c', f'source {install}/setup.bash && command -v lilo'], capture_output=True, text=True, timeout=60
    )
    assert which.stdout.strip() == str(install / 'lilo_common' / 'bin' / 'lilo'), which.stdout + which.stderr
    # The installed lilo_common carries the lilo_msgs interface files (no ROS, no source tree needed).
    copies = list((install / 'lilo_common').rglob('messages/interfaces/msg/EgoState.msg'))
    assert copies and copies[0].read_text() == (REPO / 'ros2_ws/src/lilo_msgs/msg/EgoState.msg').read_text()
    # ... and the installed module finds that copy (outside the repository, with the source tree gone).
    shutil.rmtree(src)
    site = copies[0].parents[4]
    probe = subprocess.run(
        [
            sys.executable,
            '-S',
            '-c',
            'import sys; sys.path[:0] = sys.argv[1:]; '
            'from lilo_common.messages.interfaces import interface_dir; print(interface_dir())',
            str(site),
            *[p for p in sys.path if 'site-packages' in p],
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert probe.returncode == 0, probe.stderr
    assert Path(probe.stdout.strip()) == copies[0].parents[1]
