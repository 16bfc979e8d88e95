"""The bag recorder as Jazzy's tools read it: log time = sim time (monotonic across scenarios), zstd MCAP
chunks, ros_distro jazzy and consistent file names in both metadata copies, heavy topics optional."""

import json

import yaml
from mcap.reader import make_reader
from rosbags.rosbag2 import Reader

from lilo_bringup.graph_runner import build_graph, run_graph
from lilo_common.messages import codecs
from lilo_common.messages.typestore import deserialize, make
from lilo_common.runtime import topics
from lilo_common.runtime.host import LATCHED, STREAM
from lilo_common.runtime.recorder import SCENARIO_GAP_NS, BagRecorder

STRING = 'std_msgs/msg/String'
S = 1_000_000_000


def embedded_metadata(bag):
    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as fh:
        reader = make_reader(fh)
        (record,) = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        chunks = {c.compression for c in reader.get_summary().chunk_indexes}
    return mcap_file, yaml.safe_load(record.metadata['serialized_metadata']), chunks


def log_times(bag):
    with Reader(bag) as reader:
        return [(conn.topic, t) for conn, t, _ in reader.messages()]


def test_log_time_follows_the_clock_and_stays_increasing_when_it_jumps_back(tmp_path):
    bag = tmp_path / 'run'
    rec = BagRecorder(bag, exclude={'/heavy'})
    rec.record('/latched', STRING, make(STRING, data='before any clock'), 0, LATCHED)
    for t_s in (100.0, 100.1):
        rec.record('/clock', codecs.CLOCK, codecs.clock_msg(int(t_s * 1e6)), 0, STREAM)
        rec.record('/data', STRING, make(STRING, data=f'{t_s}'), 0, STREAM)
        rec.record('/heavy', STRING, make(STRING, data='x' * 1000), 0, STREAM)
    rec.record('/clock', codecs.CLOCK, codecs.clock_msg(50_000_000), 0, STREAM)  # next scenario, earlier log
    rec.record('/data', STRING, make(STRING, data='50.0'), 0, STREAM)
    rec.record('/clock', codecs.CLOCK, codecs.clock_msg(86_400_000_000), 0, STREAM)  # next one, a day later
    rec.record('/data', STRING, make(STRING, data='86400.0'), 0, STREAM)
    rec.close()
    times = log_times(bag)
    assert [t for t, _ in times] == ['/latched'] + ['/clock', '/data'] * 4
    ns = [t for _, t in times]
    assert ns == sorted(set(ns))
    # The first scenario is on sim time itself (ties get the next nanosecond); a latched message published
    # before the first /clock is logged at it.
    assert ns[:5] == [100 * S, 100 * S + 1, 100 * S + 2, 100_100_000_000, 100_100_000_001]
    # After the jump back the bag continues one gap later, shifted by a constant that the metadata records.
    shift = 100_100_000_001 + SCENARIO_GAP_NS - 50 * S
    assert ns[5] == 50 * S + shift
    # A jump forward to another log is re-based the same way: the bag spans ticks, not the days between logs.
    shift2 = ns[6] + SCENARIO_GAP_NS - 86_400 * S
    assert ns[7] == 86_400 * S + shift2 and ns[-1] - ns[0] < 1 * S
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert json.loads(meta['custom_data']['lilo.clock_offsets_ns']) == [[50 * S, shift], [86_400 * S, shift2]]
    assert meta['ros_distro'] == 'jazzy' and meta['starting_time']['nanoseconds_since_epoch'] == 100 * S
    assert {t['topic_metadata']['name'] for t in meta['topics_with_message_count']} == {'/latched', '/clock', '/data'}
    # The copy embedded in the MCAP file agrees and names the file that is there; chunks are zstd.
    mcap_file, embedded, chunks = embedded_metadata(bag)
    assert embedded['ros_distro'] == 'jazzy' and embedded['relative_file_paths'] == [mcap_file.name]
    assert mcap_file.name == 'run.mcap' and chunks == {'zstd'}
    assert sorted(p.name for p in tmp_path.iterdir()) == ['run']  # no staging folder left


def test_a_graph_bag_is_on_the_scenarios_sim_time(small_dataset, tmp_path):
    graph = build_graph(
        small_dataset,
        'val14',
        per_type=1,
        types=['stopping_with_lead', 'starting_left_turn'],
        nodes=['planner'],
        max_iterations=5,
    )
    bag = tmp_path / 'run'
    results = run_graph(graph, record=bag)
    assert len(results) == 2
    with Reader(bag) as reader:
        messages = [(conn.topic, t, raw, conn.msgtype) for conn, t, raw in reader.messages()]
        start = reader.start_time
    clocks = [
        (t, codecs.time_us_of(deserialize(raw, kind).clock) * 1000)
        for topic, t, raw, kind in messages
        if topic == '/clock'
    ]
    offsets = {log - sim for log, sim in clocks}
    # 2 scenarios x 5 ticks; log time is sim time (ties: + a few ns) up to one shift per scenario at most
    assert len(clocks) == 10 and len({round(o, -3) for o in offsets}) <= 2 and min(offsets) < 1000
    # the second scenario's log is weeks away from the first's; the bag continues right after the first
    assert abs(clocks[5][1] - clocks[4][1]) > 86_400 * S and clocks[5][0] - clocks[4][0] < 1 * S
    assert start == clocks[0][1] > 1.6e18  # 2021: the log's own date, not 1970
    ns = [t for _, t, _, _ in messages]
    assert ns == sorted(set(ns))
    # one scenario's bag time spans its ticks at 0.1 s: ros2 bag play replays at real speed
    first = [log for log, sim in clocks[:5]]
    assert abs(first[-1] - first[0] - 4 * 100_000_000) < 1000
    assert topics.SCENE_TENSORS.name not in {m[0] for m in messages}


def test_channels_carry_the_type_hash_and_messages_their_publish_time(tmp_path):
    # what rosbag2 Jazzy's mcap plugin writes: topic_type_hash beside the QoS, publish time apart from log time
    from lilo_common.messages.typestore import typestore

    bag = tmp_path / 'run'
    rec = BagRecorder(bag)
    rec.record('/clock', codecs.CLOCK, codecs.clock_msg(100_000_000), 7_000, STREAM)
    rec.record('/data', STRING, make(STRING, data='x'), 8_000, STREAM)
    rec.close()
    (mcap_file,) = bag.glob('*.mcap')
    with open(mcap_file, 'rb') as fh:
        seen = [(channel.topic, channel.metadata, message) for _, channel, message in make_reader(fh).iter_messages()]
    for topic, metadata, _ in seen:
        msgtype = codecs.CLOCK if topic == '/clock' else STRING
        assert metadata['topic_type_hash'] == typestore().hash_rihs01(msgtype) and metadata['offered_qos_profiles']
    assert [(m.log_time, m.publish_time) for _, _, m in seen] == [(100 * S, 7_000), (100 * S + 1, 8_000)]
    with Reader(bag) as reader:  # and rosbags still reads it
        assert [conn.topic for conn, _, _ in reader.messages()] == ['/clock', '/data']
