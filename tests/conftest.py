"""Fixtures of the cross-package tests that run real rclpy and Fast DDS (tests/test_graph_dds_*.py).

``ros_env``: the environment every real-DDS test runs its nodes in, for the whole session: a ROS domain of
its own (``ROS_DOMAIN_ID``, held by an exclusive lock on ``/tmp/lilo-ros-domain-<id>.lock``, so two test
sessions on one machine never see each other's nodes), discovery on this machine only
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``) and Fast DDS (Jazzy's default RMW, named explicitly). It is
also set in this process, for the tests' own rclpy probe nodes.
"""

from __future__ import annotations

import fcntl
import os

import pytest

#: Domains tried in turn (Fast DDS maps domain d to UDP ports 7400 + 250 d; 101 is the last safe one on Linux).
DOMAINS = range(60, 101)


@pytest.fixture(scope='session')
def ros_env():
    for domain in DOMAINS:
        lock = open(f'/tmp/lilo-ros-domain-{domain}.lock', 'w')  # held for the session
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.close()
            continue
        break
    else:
        raise RuntimeError(f'every ROS domain in {DOMAINS} is held by another test session')
    env = {
        'ROS_DOMAIN_ID': str(domain),
        'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
        'RMW_IMPLEMENTATION': 'rmw_fastrtps_cpp',
    }
    with pytest.MonkeyPatch.context() as patch:
        for key, value in env.items():
            patch.setenv(key, value)
        patch.delenv('ROS_STATIC_PEERS', raising=False)
        patch.delenv('ROS_LOCALHOST_ONLY', raising=False)
        yield {**os.environ}
    lock.close()
