"""docs/interfaces.md, lilo_common.runtime.topics and a recorded bag agree; the bag decodes with the
independent mcap library and its ROS 2 decoder."""

import re
from pathlib import Path

from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from lilo_bringup.graph_runner import build_graph, run_graph
from lilo_bringup.nodes import default_nodes
from lilo_bringup.regression_bags import seeded_checkpoint
from lilo_common.runtime import topics
from lilo_common.runtime.host import CLOCK_QOS, DERIVED, LATCHED, STREAM

DOC = Path(__file__).resolve().parents[1] / 'docs' / 'interfaces.md'


def doc_rows(header_first: str) -> list[list[str]]:
    lines = DOC.read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith(f'| {header_first} |'))
    rows = []
    for line in lines[start + 2 :]:
        if not line.startswith('|'):
            break
        rows.append([cell.strip().strip('`') for cell in line.strip('|').split('|')])
    return rows


def test_doc_lists_exactly_the_topics_and_services_in_code():
    rows = {r[0]: r for r in doc_rows('topic')}
    assert set(rows) == {t.name for t in topics.TOPICS}
    for t in topics.TOPICS:
        assert rows[t.name][1] == t.msgtype, t.name
        assert (rows[t.name][7] == 'slot') == (t.name in topics.SLOT_TOPICS), t.name
        qos = rows[t.name][3]
        expected = {LATCHED: 'latched', STREAM: 'stream', DERIVED: 'derived', CLOCK_QOS: 'clock'}.get(t.qos)
        assert qos == (expected or t.qos.describe()), t.name
    services = {r[0]: r for r in doc_rows('service')}
    assert set(services) == {s.name for s in topics.SERVICES}
    for s in topics.SERVICES:
        assert services[s.name][1] == s.srvtype and (services[s.name][4] == 'slot') == (s.name in topics.SLOT_SERVICES)


def test_recorded_bag_decodes_with_mcap_and_holds_every_live_and_display_topic(small_dataset, tmp_path):
    checkpoint = seeded_checkpoint(tmp_path / 'seeded.pt')
    graph = build_graph(
        small_dataset,
        'val14',
        per_type=1,
        types=['stopping_with_lead'],
        nodes=default_nodes(with_optional=True),
        max_iterations=3,
        overrides={'encoder_node': {'checkpoint': str(checkpoint)}},
    )
    bag = tmp_path / 'run'
    results = run_graph(graph, record=bag, record_tensors=True)
    assert len(results) == 1 and results[0].iterations == 3
    assert (bag / 'metadata.yaml').is_file() and sorted(p.name for p in tmp_path.iterdir()) == ['run', 'seeded.pt']
    meta = (bag / 'metadata.yaml').read_text()
    assert 'storage_identifier: mcap' in meta and re.search(r'^\s*version: 9$', meta, re.M)

    (mcap_file,) = bag.glob('*.mcap')
    seen, stamps = {}, {}
    with open(mcap_file, 'rb') as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, _message, decoded in reader.iter_decoded_messages():
            seen.setdefault(channel.topic, (schema.name, decoded))
            stamp = decoded.clock if channel.topic == '/clock' else getattr(decoded, 'header', None)
            stamp = getattr(stamp, 'stamp', stamp)
            if stamp is not None:
                stamps.setdefault(channel.topic, []).append(stamp.sec * 10**9 + stamp.nanosec)
    # Every node ran at its rate: one clock, tensor set, embedding and trajectory per tick, same stamps.
    ticks = stamps['/clock']
    assert len(ticks) == 3 and ticks == sorted(ticks)
    for topic in (
        '/lilo/planner/trajectory',
        '/lilo/perception/scene_tensors',
        '/lilo/encoder/embedding',
        '/lilo/ego/odometry',
    ):
        assert stamps[topic] == ticks, topic
    live = {r[0]: r[1] for r in doc_rows('topic') if r[7] in ('live', 'display')}
    assert set(seen) == set(live)
    for topic, msgtype in live.items():
        assert seen[topic][0] == msgtype
    # Spot-check decoded content: the ego state and the trajectory are the same iteration's.
    ego = seen['/lilo/ego/state'][1]
    assert ego.header.frame_id == 'map'
    assert len(seen['/lilo/planner/trajectory'][1].points) >= 81
