"""Draw one moment of a recorded bag the way Foxglove's 3D panel shows it, from the bag's own display topics.

No Foxglove runs here, so this renders the viz node's MarkerArrays (``/lilo/viz/map``, ``/lilo/viz/scene``),
the planner's proposals and ``/tf`` (the view follows ``base_link``) with matplotlib, seen from above: the
picture in docs/deploy.md is made this way. Only what the bag holds is drawn; nothing is recomputed.

    python -m lilo_bringup.render_bag BAG OUT.png [--at SECONDS_FROM_START] [--span METRES]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from lilo_common.atomic import atomic_path
from lilo_common.errors import DataError, LiloError
from lilo_common.messages.codecs import time_us_of
from lilo_common.runtime import topics
from lilo_common.runtime.replay import read_bag

CUBE, LINE_STRIP, TEXT = 1, 4, 9


def _yaw(q) -> float:
    return 2.0 * math.atan2(q.z, q.w)


def _draw(ax, markers, zorder: int) -> str:
    """Draw a MarkerArray's markers; the text markers' text (the behavior) is returned for the title."""
    from matplotlib.patches import Polygon

    texts = []
    for m in markers:
        rgba = (m.color.r, m.color.g, m.color.b, m.color.a)
        if m.type == LINE_STRIP and len(m.points) >= 2:
            ax.plot(
                [p.x for p in m.points], [p.y for p in m.points], color=rgba, lw=max(0.5, 3 * m.scale.x), zorder=zorder
            )
        elif m.type == CUBE:
            h = _yaw(m.pose.orientation)
            c, s = math.cos(h), math.sin(h)
            hl, hw = m.scale.x / 2.0, m.scale.y / 2.0
            corners = [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
            xy = [(m.pose.position.x + c * a - s * b, m.pose.position.y + s * a + c * b) for a, b in corners]
            ax.add_patch(Polygon(xy, closed=True, facecolor=rgba, edgecolor='black', lw=0.4, zorder=zorder + 1))
        elif m.type == TEXT and m.text:
            texts.append(m.text)
    return '; '.join(texts)


def render_bag(bag: str | Path, out_png: str | Path, at_s: float | None = None, span_m: float = 70.0) -> Path:
    """Render the scene markers nearest ``at_s`` seconds after the bag's first tick (default: the middle)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    messages = read_bag(bag)
    scenes = [m for m in messages if m.topic == topics.SCENE_MARKERS.name and len(m.msg.markers) > 1]
    maps = [m for m in messages if m.topic == topics.MAP_MARKERS.name]
    if not scenes or not maps:
        raise DataError(f'{bag}: no {topics.SCENE_MARKERS.name} / {topics.MAP_MARKERS.name}; record it with --viz')
    stamp = [time_us_of(s.msg.markers[0].header.stamp) for s in scenes]
    target = stamp[len(stamp) // 2] if at_s is None else stamp[0] + int(at_s * 1e6)
    k = min(range(len(scenes)), key=lambda i: abs(stamp[i] - target))
    t_us = stamp[k]
    # the map drawn for this scene's scenario: the last map markers published before it
    map_msg = [m for m in maps if m.time_ns <= scenes[k].time_ns][-1].msg
    proposals = [
        m.msg
        for m in messages
        if m.topic == topics.PROPOSALS.name
        and len(m.msg.markers) > 1
        and time_us_of(m.msg.markers[0].header.stamp) == t_us
    ]
    tf = [
        tr
        for m in messages
        if m.topic == topics.TF.name
        for tr in m.msg.transforms
        if tr.child_frame_id == 'base_link' and time_us_of(tr.header.stamp) == t_us
    ]
    if not tf:
        raise DataError(f'{bag}: no map -> base_link transform at {t_us}')
    ego = tf[0].transform.translation

    fig, ax = plt.subplots(figsize=(8, 8), dpi=110)
    ax.set_facecolor('#1e1e24')
    _draw(ax, map_msg.markers, 1)
    for p in proposals:
        _draw(ax, p.markers, 3)
    behavior = _draw(ax, scenes[k].msg.markers, 5)
    ax.set_xlim(ego.x - span_m / 2, ego.x + span_m / 2)
    ax.set_ylim(ego.y - span_m / 2, ego.y + span_m / 2)
    ax.set_aspect('equal')
    ax.ticklabel_format(useOffset=False, style='plain')
    ax.set_xlabel('map x (m)')
    ax.set_ylabel('map y (m)')
    seconds = (t_us - stamp[0]) * 1e-6
    ax.set_title(f'{Path(bag).name}  t = {seconds:.1f} s\n{behavior}', fontsize=9)
    fig.tight_layout()
    out_png = Path(out_png)
    with atomic_path(out_png) as tmp:
        fig.savefig(tmp)
    plt.close(fig)
    return out_png


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='render_bag', description=__doc__.split('\n\n')[0])
    parser.add_argument('bag')
    parser.add_argument('out')
    parser.add_argument('--at', type=float, default=None, help='seconds after the first tick (default: middle)')
    parser.add_argument('--span', type=float, default=70.0, help='metres shown around the ego')
    args = parser.parse_args(argv)
    try:
        print(render_bag(args.bag, args.out, args.at, args.span))
    except LiloError as err:
        print(f'render_bag: error: {err}', file=sys.stderr)
        return 2
    return 0


if __name__ == '__main__':
    sys.exit(main())
