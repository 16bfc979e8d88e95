"""Record a graph's topics to a rosbag2 (storage MCAP, metadata version 9: Jazzy's defaults) via rosbags.

Connections carry the message definition and RIHS01 hash from the shared typestore and the publisher's
offered QoS, so ``ros2 bag info`` and the mcap library see the same schema a ROS recorder would write.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer

from lilo_common.errors import ConfigError
from lilo_common.messages.typestore import serialize, typestore
from lilo_common.runtime.host import QoS

BAG_VERSION = 9
_ZERO = QosTime(0, 0)


def offered_qos(qos: QoS) -> Qos:
    return Qos(
        QosHistory.KEEP_LAST,
        qos.depth,
        QosReliability.RELIABLE if qos.reliable else QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL if qos.transient_local else QosDurability.VOLATILE,
        _ZERO,
        _ZERO,
        QosLiveliness.AUTOMATIC,
        _ZERO,
        False,
    )


class BagRecorder:
    """Write every message handed to :meth:`record`; the bag appears complete at ``path`` on :meth:`close`.

    The bag is written to ``<path>.partial`` and renamed at the end, so an interrupted run leaves no bag
    that looks complete.
    """

    def __init__(self, path: str | Path):
        self.path = Path(path)
        if self.path.exists():
            raise ConfigError(f'bag {self.path} already exists; choose a new folder')
        self._partial = self.path.with_name(self.path.name + '.partial')
        if self._partial.exists():
            shutil.rmtree(self._partial)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._writer = Writer(self._partial, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.open()
        self._connections = {}
        self._last_ns = -1
        self.count = 0

    def record(self, topic: str, msgtype: str, msg, time_ns: int, qos: QoS) -> None:
        """Write one message. Bag times are made strictly increasing (ties and the backward clock jump
        between scenarios get the next nanosecond), so every reader replays them in publication order."""
        time_ns = max(int(time_ns), self._last_ns + 1)
        self._last_ns = time_ns
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._writer.add_connection(
                topic, msgtype, typestore=typestore(), offered_qos_profiles=[offered_qos(qos)]
            )
            self._connections[topic] = conn
        self._writer.write(conn, time_ns, serialize(msg, msgtype))
        self.count += 1

    def close(self) -> None:
        self._writer.close()
        # rosbags names the storage file after the folder; keep ROS's <name>/<name>_0.mcap-style consistency.
        for item in self._partial.iterdir():
            if item.name.startswith(self._partial.name):
                item.rename(self._partial / item.name.replace(self._partial.name, self.path.name, 1))
        meta = self._partial / 'metadata.yaml'
        meta.write_text(meta.read_text().replace(self._partial.name, self.path.name))
        self._partial.rename(self.path)
