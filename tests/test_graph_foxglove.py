"""The committed Foxglove layout names only topics and fields the graph has, and a recorded bag renders
from its own display topics (lilo_bringup.render_bag, the docs picture)."""

import json
import re
from pathlib import Path

import pytest

from lilo_bringup.graph_runner import build_graph, run_graph
from lilo_bringup.render_bag import render_bag
from lilo_common.errors import DataError
from lilo_common.messages.typestore import message_class
from lilo_common.runtime import topics

REPO = Path(__file__).resolve().parents[1]
LAYOUT = REPO / 'docs' / 'foxglove' / 'lilodriver.layout.json'


def test_the_layout_uses_real_topics_fields_and_frames():
    layout = json.loads(LAYOUT.read_text())
    types = {t.name: t.msgtype for t in topics.TOPICS}
    panels = layout['configById']
    scene = panels['3D!lilo-scene']
    assert scene['followTf'] == 'base_link' and set(scene['topics']) <= set(types)
    for topic in (topics.MAP_MARKERS.name, topics.SCENE_MARKERS.name, topics.PROPOSALS.name):
        assert scene['topics'][topic]['visible']
    paths = [p['value'] for p in panels['Plot!lilo-speed']['paths']]
    paths += [c['topicPath'] for k, c in panels.items() if k.startswith('RawMessages!')]
    for path in paths:
        topic, _, field = path.partition('.')
        assert topic in types, topic
        if field:
            assert field in message_class(types[topic]).__dataclass_fields__, path
    # every panel of the tree is configured
    used = re.findall(r'"(\w+![\w-]+)"', json.dumps(layout['layout']))
    assert set(used) == set(panels)


def test_a_recorded_bag_renders_from_its_markers(small_dataset, tmp_path):
    graph = build_graph(
        small_dataset,
        'val14',
        per_type=1,
        types=['waiting_for_pedestrian_to_cross'],
        nodes=['planner', 'viz'],
        max_iterations=4,
    )
    bag = tmp_path / 'bag'
    run_graph(graph, record=bag)
    out = render_bag(bag, tmp_path / 'scene.png')
    from matplotlib.image import imread

    image = imread(out)
    assert image.shape[0] > 400 and image.std() > 0.05  # a drawn scene, not a blank canvas
    plain = tmp_path / 'plain'
    run_graph(
        build_graph(
            small_dataset, 'val14', per_type=1, types=['stopping_with_lead'], nodes=['planner'], max_iterations=2
        ),
        record=plain,
    )
    with pytest.raises(DataError, match='record it with --viz'):
        render_bag(plain, tmp_path / 'none.png')
