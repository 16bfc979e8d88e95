"""The pip route's ROS install (``make venv``: the Jazzy wheels of requirements-ros.txt, then
scripts/build_ros_interfaces.sh): lilo_msgs and tf2_msgs' messages are built by rosidl into this venv, with
the RIHS01 type hashes the project's own typestore computes (so a ROS-less bag and a DDS graph agree on every
type), and the wheels' exported CMake files name this machine's Python and numpy headers."""

from __future__ import annotations

import importlib.util
import json
import sys
import sysconfig
from pathlib import Path

import numpy

from lilo_common.messages.typestore import typestore

REPO = Path(__file__).resolve().parents[1]
PREFIX = Path(sys.prefix)


def load_repoint():
    spec = importlib.util.spec_from_file_location('repoint_ros_cmake', REPO / 'scripts' / 'repoint_ros_cmake.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def rosidl_hashes(package: str) -> dict[str, str]:
    """``pkg/msg/Name`` -> the RIHS01 hash rosidl wrote into ``share/<pkg>/msg/<Name>.json``."""
    hashes = {}
    for kind in ('msg', 'srv'):
        for path in sorted((PREFIX / 'share' / package / kind).glob('*.json')):
            for entry in json.loads(path.read_text())['type_hashes']:
                hashes[entry['type_name']] = entry['hash_string']
    return hashes


def test_lilo_msgs_and_tf2_msgs_are_built_by_rosidl_into_the_venv():
    import lilo_msgs.msg
    import lilo_msgs.srv
    import tf2_msgs.msg

    for module in (lilo_msgs.msg, lilo_msgs.srv, tf2_msgs.msg):
        assert Path(module.__file__).resolve().is_relative_to(PREFIX.resolve()), module.__file__
    names = sorted(p.stem for p in (REPO / 'ros2_ws/src/lilo_msgs/msg').glob('*.msg'))
    assert all(hasattr(lilo_msgs.msg, n) for n in names) and hasattr(lilo_msgs.srv, 'AddExperience')
    assert hasattr(tf2_msgs.msg, 'TFMessage')


def test_rosidl_type_hashes_equal_the_typestore_ones():
    store = typestore()
    got = {**rosidl_hashes('lilo_msgs'), **rosidl_hashes('tf2_msgs')}
    # each file also lists the types it refers to (std_msgs, service_msgs ...): compare the packages' own
    messages = [n for n in got if n.startswith(('lilo_msgs/msg/', 'tf2_msgs/msg/'))]
    assert len([n for n in messages if n.startswith('lilo_msgs/')]) == len(
        list((REPO / 'ros2_ws/src/lilo_msgs/msg').glob('*.msg'))
    )
    assert 'tf2_msgs/msg/TFMessage' in messages
    for name in messages:
        assert got[name] == store.hash_rihs01(name), name


def test_no_exported_cmake_file_names_a_missing_python_or_numpy_folder():
    repoint = load_repoint()
    files = sorted(PREFIX.glob('share/*/cmake/*__rosidl_generator_pyExport.cmake'))
    assert len(files) >= 15  # the message wheels' and ours
    for path in files:
        for match in repoint._INCLUDES.finditer(path.read_text()):
            for entry in match.group(2).split(';'):
                assert Path(entry).exists(), f'{path.name} names {entry}'


def test_repointing_replaces_only_missing_header_folders_and_is_idempotent(tmp_path):
    repoint = load_repoint()
    export = tmp_path / 'share' / 'std_msgs' / 'cmake' / 'export_std_msgs__rosidl_generator_pyExport.cmake'
    export.parent.mkdir(parents=True)
    kept = tmp_path / 'include'
    kept.mkdir()
    builder = '/opt/python/cp311-cp311'
    export.write_text(
        'set_target_properties(std_msgs::x PROPERTIES\n'
        f'  INTERFACE_INCLUDE_DIRECTORIES "{builder}/include/python3.11;'
        f'{builder}/lib/python3.11/site-packages/numpy/_core/include;{kept};/gone/elsewhere"\n)\n'
    )
    py, np_inc = sysconfig.get_paths()['include'], numpy.get_include()
    assert repoint.repoint(tmp_path, py, np_inc) == [export]
    assert f'INTERFACE_INCLUDE_DIRECTORIES "{py};{np_inc};{kept};/gone/elsewhere"' in export.read_text()
    assert repoint.repoint(tmp_path, py, np_inc) == []
