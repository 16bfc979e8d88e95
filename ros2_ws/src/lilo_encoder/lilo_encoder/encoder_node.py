"""encoder node: the scene embedding and scenario-type probabilities of every scene-tensor message.

A thin adapter around :class:`lilo_encoder.inference.SceneEmbedder`, loaded from the ``checkpoint``
parameter. The checkpoint's perception config must match the tensors it receives (shapes are checked).
It reports up on ``/lilo/graph/ready`` once the checkpoint is loaded and its subscriptions exist, and
acknowledges each scenario when its route arrives (it needs nothing else), so sim_bridge starts no scenario
whose scene tensors it would miss.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from lilo_common.errors import DataError
from lilo_common.messages import codecs
from lilo_common.runtime import topics
from lilo_common.runtime.host import LiloNode
from lilo_common.runtime.parameters import ParamSpec
from lilo_common.runtime.readiness import Readiness
from lilo_encoder.checkpoint import default_checkpoint_path
from lilo_encoder.inference import SceneEmbedder, stack_tensors
from lilo_perception.scene_messages import data_to_scene


def file_hash(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


class EncoderNode(LiloNode):
    NAME = 'encoder_node'
    PACKAGE = 'lilo_encoder'
    PARAMETERS = (
        ParamSpec('checkpoint', str, 'encoder checkpoint (.pt); empty: the packaged default'),
        ParamSpec('threads', int, 'torch CPU threads', minimum=1, maximum=64),
    )

    def __init__(self, host):
        super().__init__(host)
        path = Path(self.params.checkpoint) if self.params.checkpoint else default_checkpoint_path()
        self.embedder = SceneEmbedder(path, threads=self.params.threads)
        self.checkpoint_hash = file_hash(path)
        self.pub = host.create_publisher(
            topics.SCENE_EMBEDDING.name, topics.SCENE_EMBEDDING.msgtype, topics.SCENE_EMBEDDING.qos
        )
        self.subscribe(topics.SCENE_TENSORS, self.on_tensors)
        self.subscribe(topics.ROUTE, self.on_route)
        self.log.info(
            'encoder checkpoint %s (%s), %d classes', path, self.checkpoint_hash, len(self.embedder.ckpt.classes)
        )
        self.readiness = Readiness(host)
        self.readiness.up()

    def on_route(self, msg) -> None:
        self.readiness.scenario(codecs.msg_to_route(msg).scenario_token)

    def on_tensors(self, msg) -> None:
        data = codecs.msg_to_scene_tensors(msg)
        try:
            batch = stack_tensors([data_to_scene(data)])
            embedding, probs = self.embedder.embed_batch(batch)
        except (RuntimeError, TypeError, ValueError) as err:
            raise DataError(f'scene tensors at {data.time_us} do not fit the encoder checkpoint: {err}') from err
        self.pub.publish(
            codecs.embedding_to_msg(
                codecs.EmbeddingData(
                    data.scenario_token,
                    data.time_us,
                    embedding[0],
                    list(self.embedder.ckpt.classes),
                    probs[0],
                    self.checkpoint_hash,
                )
            )
        )


def main(args=None) -> int:
    from lilo_common.runtime.rclpy_host import main_for

    return main_for(EncoderNode, args)


if __name__ == '__main__':  # python -m lilo_encoder.encoder_node --ros-args --params-file FILE
    raise SystemExit(main())
