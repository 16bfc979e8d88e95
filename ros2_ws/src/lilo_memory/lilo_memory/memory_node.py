"""memory node: the retrieval of every scene embedding; add-experience and evolve services.

A thin adapter around :class:`lilo_memory.bank.MemoryBank`. Each embedding (refused when it names another
encoder checkpoint than the memory's) is looked up and the :class:`~lilo_memory.retrieval.Retrieval`
published whole (:mod:`lilo_memory.retrieval_msg`). ``add_experience`` stores the experience with its
behavior and score and updates the clusters incrementally. ``evolve`` starts :func:`lilo_memory.evolve.evolve`
on a thread with its own SQLite connection, outside the node's callbacks; the node keeps serving from its
view meanwhile, and a steady timer reloads that view (records, index, clusters) in one step once the evolve
has committed, so a callback never sees half of it. Experiences added through the service carry no log, so evolve cannot simulate them:
their stored result counts in retrieval, not in tuning or validation.

Readiness: up on ``/lilo/graph/ready`` once the memory is open and the endpoints exist; each scenario is
acknowledged when its route arrives (the memory needs nothing per scenario).
"""

from __future__ import annotations

import json
import threading

from lilo_common.errors import LiloError
from lilo_common.messages import codecs
from lilo_common.messages.typestore import make
from lilo_common.runtime import topics
from lilo_common.runtime.host import LiloNode
from lilo_common.runtime.parameters import ParamSpec
from lilo_common.runtime.readiness import Readiness
from lilo_memory.bank import Experience, MemoryBank, SimResult
from lilo_memory.evolve import evolve, update_clusters
from lilo_memory.retrieval_msg import retrieval_to_msg
from lilo_planner.behavior import BehaviorParameters

ONLINE_SPLIT = 'online'


class MemoryNode(LiloNode):
    NAME = 'memory_node'
    PACKAGE = 'lilo_memory'
    PARAMETERS = (
        ParamSpec('memory', str, 'memory file (SQLite, made by `lilo memory init`)'),
        ParamSpec('data_dir', str, 'dataset folder holding the logs of the stored experiences (for evolve)'),
        ParamSpec('k', int, 'neighbours per retrieval', minimum=1, maximum=256),
        ParamSpec('grid', str, 'evolve grid: a packaged name (default, small) or a grid YAML file'),
        ParamSpec('halving', bool, 'evolve with successive halving instead of the full grid'),
        ParamSpec('workers', int, 'evolve simulation processes', minimum=1, maximum=64),
        ParamSpec('refresh_period_s', float, 'steady period to pick up committed evolves', minimum=0.01, maximum=60.0),
    )

    def __init__(self, host):
        super().__init__(host)
        self.bank = MemoryBank.open(self.params.memory)
        self._evolving: threading.Thread | None = None
        self._evolve_done = threading.Event()
        self.last_evolve: dict | str | None = None
        self.pub = host.create_publisher(
            topics.MEMORY_RETRIEVAL.name, topics.MEMORY_RETRIEVAL.msgtype, topics.MEMORY_RETRIEVAL.qos
        )
        self.subscribe(topics.SCENE_EMBEDDING, self.on_embedding)
        self.subscribe(topics.ROUTE, self.on_route)
        host.create_service(topics.ADD_EXPERIENCE.name, topics.ADD_EXPERIENCE.srvtype, self.on_add)
        host.create_service(topics.EVOLVE_MEMORY.name, topics.EVOLVE_MEMORY.srvtype, self.on_evolve)
        self.timer(self.params.refresh_period_s, self.on_refresh, steady=True)
        self.log.info(
            'memory %s: %d records, %d clusters, encoder %s',
            self.bank.path,
            len(self.bank),
            len(self.bank.clusters),
            self.bank.encoder_hash,
        )
        self.readiness = Readiness(host)
        self.readiness.up()

    def on_route(self, msg) -> None:
        self.readiness.scenario(codecs.msg_to_route(msg).scenario_token)

    def on_embedding(self, msg) -> None:
        """An embedding that does not decode or fit the memory is refused by the error policy."""
        data = codecs.msg_to_embedding(msg)
        r = self.bank.search(data.embedding, self.params.k, data.checkpoint_hash or None)
        self.pub.publish(retrieval_to_msg(r, data.scenario_token, data.time_us))

    def on_add(self, request):
        response = f'{topics.ADD_EXPERIENCE.srvtype}_Response'
        try:
            parameters = json.loads(request.behavior_parameters_json or '{}')
            behavior = BehaviorParameters.from_dict(
                {**parameters, 'name': request.behavior_name or 'default'}, source='add_experience behavior'
            )
            metrics = json.loads(request.metrics_json or '{}')
            exp = Experience(
                request.scenario_token, '', '', '', request.scenario_type, ONLINE_SPLIT, request.embedding, ''
            )
            result = SimResult(
                request.scenario_token, behavior, self.bank.code_version, 'ok', float(request.score), metrics
            )
            exp_id = self.bank.add(exp, self.bank.encoder_hash, result)
            update_clusters(self.bank)
        except (LiloError, ValueError) as err:
            return make(response, success=False, message=str(err))
        row = self.bank.row_of[request.scenario_token]
        return make(
            response, success=True, message='stored', experience_id=exp_id, cluster_id=int(self.bank.labels[row])
        )

    def on_evolve(self, request):
        response = f'{topics.EVOLVE_MEMORY.srvtype}_Response'
        if self._evolving is not None and self._evolving.is_alive():
            return make(response, success=False, message='an evolve is already running')
        self._evolve_done.clear()
        self._evolving = threading.Thread(target=self._evolve, name='memory-evolve', daemon=True)
        self._evolving.start()
        return make(response, success=True, message='evolve started')

    def _evolve(self) -> None:
        p = self.params
        try:
            with MemoryBank.open(p.memory) as writer:
                self.last_evolve = evolve(writer, p.data_dir, grid=p.grid, halving=p.halving, workers=p.workers)
        except LiloError as err:
            self.last_evolve = f'evolve failed: {err}'
        finally:
            self._evolve_done.set()

    def on_refresh(self) -> None:
        if self._evolve_done.is_set():
            self._evolve_done.clear()
            if isinstance(self.last_evolve, str):
                self.log.error('%s', self.last_evolve)
            else:
                self.log.info('evolved %d cluster(s)', len(self.last_evolve['clusters_evolved']))
        self.bank.refresh()

    def wait_for_evolve(self, timeout_s: float | None = None) -> bool:
        """Block until a running evolve has finished (tests, tools); True when none is running any more."""
        thread = self._evolving
        if thread is not None:
            thread.join(timeout_s)
        return thread is None or not thread.is_alive()

    def close(self) -> None:
        self.wait_for_evolve()
        self.bank.close()


def main(args=None) -> int:
    from lilo_common.runtime.rclpy_host import main_for

    return main_for(MemoryNode, args)


if __name__ == '__main__':  # python -m lilo_memory.memory_node --ros-args --params-file FILE
    raise SystemExit(main())
