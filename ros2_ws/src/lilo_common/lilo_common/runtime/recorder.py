"""Record a graph's topics to a rosbag2 (storage MCAP, metadata version 9: Jazzy's defaults) via rosbags.

Connections carry the message definition and RIHS01 hash from the shared typestore and the publisher's
offered QoS, so ``ros2 bag info`` and the mcap library see the same schema a ROS recorder would write.

The bag's timeline is sim time. A message is logged at the newest ``/clock`` time seen, so ``ros2 bag info``
shows the scenario's own date and ``ros2 bag play`` (with ``--clock``) replays at real speed. Scenarios come
from different logs, so ``/clock`` jumps when the next one starts, back or forward by days; the recorder then
shifts the rest of the bag by a constant offset so that it continues :data:`SCENARIO_GAP_NS` after the last
message (a forward step of more than :data:`SCENARIO_JUMP_NS` is such a jump: a tick steps /clock 0.1 s), so a
bag of several scenarios spans their ticks, not the weeks between their logs, and log times stay strictly
increasing (ties get the next nanosecond): every reader replays the messages in publication order. Within a scenario, log time minus the shift equals ``/clock``; the shifts are listed in
the metadata's ``custom_data`` (``lilo.clock_offsets_ns``). Messages published before the first ``/clock``
(latched node state) are logged at the first ``/clock`` time.

As rosbag2 Jazzy's mcap plugin does (``rosbag2_storage_mcap/src/mcap_storage.cpp``), each channel carries
``topic_type_hash`` (the RIHS01 hash) beside ``offered_qos_profiles`` in its metadata, and a message's
``publish_time`` is when it was published (rosbag2's ``send_timestamp``; here the publishing host's system
clock, which the lockstep host keeps as its steady clock) apart from its ``log_time`` on the sim timeline.
rosbags' MCAP writer (pinned 0.11.9) writes neither, so :class:`_JazzyMcapWriter` extends it.

Chunks are compressed with zstd: MCAP storage-level compression, the one rosbags' MCAP writer offers
(``CompressionMode.STORAGE``; the mcap library would also write lz4), and one of the three chunk
compressions rosbag2 Jazzy's mcap plugin reads (none, lz4, zstd: ``rosbag2_storage_mcap/src/mcap_storage.cpp``).
The metadata's rosbag2 ``compression_mode`` stays empty, as for ``ros2 bag record --storage-preset-profile
zstd_fast``. ``exclude`` leaves topics out (the scene tensors are most of a bag's size).
"""

from __future__ import annotations

import json
import shutil
from io import BytesIO
from pathlib import Path

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.rosbag2.enums import CompressionFormat, CompressionMode
from rosbags.rosbag2.storage_mcap import (
    Channel,
    McapWriter,
    write_channel,
    write_record,
    write_string,
    write_uint16,
    write_uint32,
    write_uint64,
)

from lilo_common.atomic import write_text_atomic
from lilo_common.errors import ConfigError
from lilo_common.messages.codecs import CLOCK, time_us_of
from lilo_common.messages.typestore import serialize, typestore
from lilo_common.runtime.host import QoS

BAG_VERSION = 9
ROS_DISTRO = 'jazzy'
#: Where the next scenario starts on the bag's timeline after /clock jumped back (one 10 Hz tick).
SCENARIO_GAP_NS = 100_000_000
#: A forward /clock step larger than this starts another scenario's log (sim_bridge steps /clock 0.1 s a tick).
SCENARIO_JUMP_NS = 1_000_000_000
CLOCK_TOPIC = '/clock'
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


class _JazzyMcapWriter(McapWriter):
    """rosbags' MCAP storage writer with what rosbag2 Jazzy writes besides (module doc): the channels'
    ``topic_type_hash`` metadata, and each message's publish time (:attr:`publish_time_ns`, set before each
    write) apart from its log time. The two methods follow rosbags 0.11.9's own, record for record."""

    publish_time_ns: int = 0

    def add_connection(self, connection, offered_qos_profiles: str) -> None:
        metadata = BytesIO()
        for key, value in (('offered_qos_profiles', offered_qos_profiles), ('topic_type_hash', connection.digest)):
            write_string(metadata, key)
            write_string(metadata, value)
        ext = connection.ext
        self.channels.append(
            Channel(connection.id, connection.msgtype, connection.topic, ext.serialization_format, metadata.getvalue())
        )
        self.channel_stats[connection.id] = 0
        write_channel(self.chunk.bio, self.channels[-1], self.schemas)

    def write(self, connection, timestamp: int, data) -> None:
        self.message_start_time = min(timestamp, self.message_start_time)
        self.message_end_time = max(timestamp, self.message_end_time)
        self.channel_stats[connection.id] += 1
        self.chunk.message_start_time = min(timestamp, self.chunk.message_start_time)
        self.chunk.message_end_time = max(timestamp, self.chunk.message_end_time)
        self.chunk.msgs[connection.id].append((timestamp, self.chunk.bio.tell()))
        rec = BytesIO()
        write_uint16(rec, connection.id)
        write_uint32(rec, 0)
        write_uint64(rec, timestamp)
        write_uint64(rec, self.publish_time_ns)
        rec.write(data)
        write_record(self.chunk.bio, 0x05, rec)
        if self.chunk.bio.tell() > 2**20:
            self.close_chunk()


class SimTimeline:
    """Log times from ``/clock``: equal to sim time up to a per-scenario shift, strictly increasing, with
    :data:`SCENARIO_GAP_NS` between one scenario's last message and the next one's first."""

    def __init__(self, gap_ns: int = SCENARIO_GAP_NS):
        self.gap_ns = gap_ns
        self.clock_ns: int | None = None
        self.offset_ns = 0
        self.offsets: list[tuple[int, int]] = []  # (sim time where a shift starts, shift)
        self.last_ns = -1

    def on_clock(self, clock_ns: int) -> None:
        if self.clock_ns is not None and (
            clock_ns + self.offset_ns <= self.last_ns or clock_ns - self.clock_ns > SCENARIO_JUMP_NS
        ):
            self.offset_ns = self.last_ns + self.gap_ns - clock_ns
            self.offsets.append((clock_ns, self.offset_ns))
        self.clock_ns = clock_ns

    def stamp(self) -> int:
        """The log time of a message published now (requires a /clock first)."""
        self.last_ns = max(self.clock_ns + self.offset_ns, self.last_ns + 1)
        return self.last_ns


class BagRecorder:
    """Write every message handed to :meth:`record`; the bag appears complete at ``path`` on :meth:`close`.

    The bag is written into a hidden folder beside ``path`` under its final name (so the storage file and
    the rosbag2 metadata that the MCAP file embeds already name ``<name>.mcap``) and renamed at the end: an
    interrupted run leaves no bag that looks complete.
    """

    def __init__(self, path: str | Path, exclude: tuple[str, ...] | set[str] = ()):
        self.path = Path(path)
        if self.path.exists():
            raise ConfigError(f'bag {self.path} already exists; choose a new folder')
        self.exclude = set(exclude)
        self._staging = self.path.with_name(f'.{self.path.name}.partial')
        if self._staging.exists():
            shutil.rmtree(self._staging)
        self._staging.mkdir(parents=True)
        self._writer = Writer(self._staging / self.path.name, version=BAG_VERSION, storage_plugin=StoragePlugin.MCAP)
        self._writer.STORAGE_PLUGINS = {**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _JazzyMcapWriter}
        self._writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        self._writer.open()
        self._jazzy_metadata()
        self._connections = {}
        self._pending: list[tuple[str, str, object, QoS]] = []
        self.timeline = SimTimeline()
        self.count = 0

    def _jazzy_metadata(self) -> None:
        """rosbags writes ``ros_distro: rosbags`` into both metadata copies; a Jazzy recorder writes jazzy."""
        storage = self._writer.storage
        close = storage.close

        def close_as_jazzy(version, metadata):
            close(version, metadata.replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}'))

        storage.close = close_as_jazzy

    def record(self, topic: str, msgtype: str, msg, published_ns: int, qos: QoS) -> None:
        """Write one message at the bag's sim-time timeline; ``published_ns``: when it was published, on the
        publisher's system clock (the tap's steady time), the message's publish time."""
        if topic in self.exclude:
            return
        if msgtype == CLOCK and topic == CLOCK_TOPIC:
            self.timeline.on_clock(time_us_of(msg.clock) * 1000)
            pending, self._pending = self._pending, []
            for item in pending:
                self._write(*item)
        if self.timeline.clock_ns is None:
            self._pending.append((topic, msgtype, msg, published_ns, qos))
            return
        self._write(topic, msgtype, msg, published_ns, qos)

    def _write(self, topic, msgtype, msg, published_ns, qos) -> None:
        conn = self._connections.get(topic)
        if conn is None:
            conn = self._writer.add_connection(
                topic, msgtype, typestore=typestore(), offered_qos_profiles=[offered_qos(qos)]
            )
            self._connections[topic] = conn
        self._writer.storage.publish_time_ns = published_ns
        self._writer.write(conn, self.timeline.stamp(), serialize(msg, msgtype))
        self.count += 1

    def close(self) -> None:
        if self._pending:  # no /clock ever came: keep what was published, at time zero
            self.timeline.on_clock(0)
            for item in self._pending:
                self._write(*item)
        if self.timeline.offsets:
            self._writer.set_custom_data('lilo.clock_offsets_ns', json.dumps(self.timeline.offsets))
        self._writer.close()
        inner = self._staging / self.path.name
        meta = inner / 'metadata.yaml'
        write_text_atomic(meta, meta.read_text().replace('ros_distro: rosbags', f'ros_distro: {ROS_DISTRO}'))
        inner.rename(self.path)
        self._staging.rmdir()
