"""The graph's nodes, in one place: the graph runner, ``scripts/bringup.sh``, the colcon test and the docs all
read this table, so adding a node is one row here (plus its package's console script).

``python -m lilo_bringup.nodes`` prints one line per node for bringup.sh:
``key executable package available frame_subscriber acknowledges optional needs_memory command params``:
``command`` is the installed executable bringup starts (``-`` when none is installed: then
``python -m <module>``), ``params`` the package's ``config/<executable>.param.yaml`` (``-`` when missing).
``python -m lilo_bringup.nodes --lockstep`` prints, one line per node, ``executable name:=value ...``: the
parameters of :func:`lockstep_parameters`, which bringup's ``--lockstep`` adds to each node's command line.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from dataclasses import dataclass
from pathlib import Path

from lilo_common.errors import ConfigError


@dataclass(frozen=True)
class GraphNode:
    key: str  # the name --without takes
    executable: str  # the ROS node name, console script and param-file stem (config/<executable>.param.yaml)
    package: str
    module: str
    class_name: str
    frame_subscriber: bool  # subscribes the simulator's frame stream (sim_bridge waits for the match)
    acknowledges: bool  # up and acknowledging each scenario on /lilo/graph/ready (sim_bridge waits for it)
    optional: bool = False  # left out unless asked for (display only)
    needs_memory: bool = False  # in the graph only with a memory (``--memory M``): the LiloDriver stages

    @property
    def available(self) -> bool:
        """Whether its module is installed (the memory and reasoner nodes arrive with their packages)."""
        try:
            return importlib.util.find_spec(self.module) is not None
        except ModuleNotFoundError:
            return False

    def installed_executable(self) -> Path | None:
        """Where the node's executable is installed: ``<prefix>/lib/<pkg>/<exe>`` of a colcon install, found
        through ``AMENT_PREFIX_PATH`` as ``ros2 run`` finds it; else the console script a pip install put beside
        this interpreter (the pip route has no ament index for the lilo packages); else None."""
        from lilo_common.ament import package_prefix

        candidates = []
        prefix = package_prefix(self.package)
        if prefix is not None:
            candidates.append(prefix / 'lib' / self.package / self.executable)
        candidates.append(Path(sys.executable).parent / self.executable)
        return next((c for c in candidates if c.is_file() and os.access(c, os.X_OK)), None)

    def param_file(self) -> Path | None:
        """The package's ``config/<executable>.param.yaml`` (share folder, installed share or source tree)."""
        from lilo_common.runtime.parameters import package_config_file

        try:
            return package_config_file(self.package, f'{self.executable}.param.yaml')
        except (ConfigError, ImportError):
            return None

    def load(self) -> type:
        """The node class, imported on demand (the encoder pulls in torch, a planner-only graph does not)."""
        if not self.available:
            raise ConfigError(f'node {self.key}: module {self.module} is not installed')
        return getattr(importlib.import_module(self.module), self.class_name)


SIM_BRIDGE = GraphNode(
    'sim_bridge', 'sim_bridge_node', 'lilo_sim_bridge', 'lilo_sim_bridge.sim_bridge_node', 'SimBridgeNode', False, False
)
#: Every node besides sim_bridge, in the order the lockstep host adds them (and so calls them back on a
#: shared topic): perception -> encoder -> memory -> reasoner -> planner, as data flows in one tick.
NODES = (
    GraphNode(
        'perception',
        'perception_node',
        'lilo_perception',
        'lilo_perception.perception_node',
        'PerceptionNode',
        True,
        True,
    ),
    GraphNode('encoder', 'encoder_node', 'lilo_encoder', 'lilo_encoder.encoder_node', 'EncoderNode', False, True),
    # memory: subscribes the embedding, publishes MemoryRetrieval, serves add_experience and evolve
    GraphNode(
        'memory', 'memory_node', 'lilo_memory', 'lilo_memory.memory_node', 'MemoryNode', False, True, needs_memory=True
    ),
    # reasoner: subscribes the motion description and the retrieval, publishes the behavior command every 15 s
    GraphNode(
        'reasoner',
        'reasoner_node',
        'lilo_reasoner',
        'lilo_reasoner.reasoner_node',
        'ReasonerNode',
        False,
        True,
        needs_memory=True,
    ),
    GraphNode('planner', 'planner_node', 'lilo_planner', 'lilo_planner.planner_node', 'PlannerNode', True, True),
    # viz: display only (not counted as a frame subscriber: missing its first frames costs nothing)
    GraphNode('viz', 'viz_node', 'lilo_bringup', 'lilo_bringup.viz_node', 'VizNode', False, False, optional=True),
)
#: The bag recorder of a multi-process graph (bringup --record): it subscribes every topic over the middleware.
#: Not a graph node (it neither acts nor is waited for by name; sim_bridge waits for its subscriptions).
RECORDER = GraphNode(
    'recorder', 'recorder_node', 'lilo_bringup', 'lilo_bringup.recorder_node', 'RecorderNode', False, False, True
)
BY_KEY = {n.key: n for n in (SIM_BRIDGE, *NODES)}


def node(key: str) -> GraphNode:
    try:
        return BY_KEY[key]
    except KeyError:
        raise ConfigError(f'unknown node {key!r}; known: {", ".join(BY_KEY)}') from None


def default_nodes(with_optional: bool = False, with_memory: bool = False) -> tuple[str, ...]:
    """The keys of every installed node (the display node only when asked for; memory and reasoner only with a
    memory: without one the planner drives its configured behavior, as PDM-Closed)."""
    return tuple(
        n.key
        for n in NODES
        if n.available and (with_optional or not n.optional) and (with_memory or not n.needs_memory)
    )


#: sim_bridge's wait for a tick's trajectory in lockstep: past the reasoner's own bound in lockstep (the answer
#: and its rationale, MAX_WAIT_S each, then the memory vote), so only a dead or hung node makes a tick brake.
LOCKSTEP_TRAJECTORY_TIMEOUT_S = 1800.0


def planner_waits_for_decisions() -> dict[str, dict]:
    """The planner's parameters that make it plan each decision frame only with that frame's decision (its
    ``decision_period_s``, the reasoner's ``period_s`` from its param file), as the direct run does; empty
    without an installed reasoner."""
    reasoner = node('reasoner')
    if not reasoner.available:
        return {}
    from lilo_common.runtime.parameters import load_param_file

    period_s = float(load_param_file(reasoner.param_file(), reasoner.executable)['period_s'])
    return {node('planner').executable: {'decision_period_s': period_s}}


def lockstep_parameters() -> dict[str, dict]:
    """Per node executable, the parameters that make a multi-process graph run as the lockstep host does: the
    simulation waits for the model. The reasoner decides in its callback and waits for the model
    (lilo_reasoner.config.LOCKSTEP); the planner waits for each decision (:func:`planner_waits_for_decisions`);
    sim_bridge waits :data:`LOCKSTEP_TRAJECTORY_TIMEOUT_S` for each trajectory instead of the vehicle's 2 s.
    Without an installed reasoner only sim_bridge's part."""
    params = {SIM_BRIDGE.executable: {'trajectory_timeout_s': LOCKSTEP_TRAJECTORY_TIMEOUT_S}}
    if node('reasoner').available:
        from lilo_reasoner.config import LOCKSTEP

        params[node('reasoner').executable] = {**LOCKSTEP, 'blocking': True}
        params.update(planner_waits_for_decisions())
    return params


def ros_value(value) -> str:
    """A parameter value as ``--ros-args -p name:=value`` takes it (YAML)."""
    return str(value).lower() if isinstance(value, bool) else str(value)


def main(argv: list[str] | None = None) -> int:
    if argv == ['--lockstep']:
        for exe, values in lockstep_parameters().items():
            print(exe, *(f'{k}:={ros_value(v)}' for k, v in values.items()))
        return 0
    for n in (SIM_BRIDGE, *NODES, RECORDER):
        flags = (n.available, n.frame_subscriber, n.acknowledges, n.optional, n.needs_memory)
        command = (n.installed_executable() or '-') if n.available else '-'
        params = (n.param_file() or '-') if n.available else '-'
        print(n.key, n.executable, n.package, *(int(f) for f in flags), command, params)
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
