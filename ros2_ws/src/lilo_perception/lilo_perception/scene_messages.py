"""Scene tensors to and from the scene-tensors message content, and one frame's scene from the frame stream.

The perception node publishes what :func:`frame_scene` builds, the encoder node reads it back with
:func:`data_to_scene`; both nodes stay thin adapters. Masks travel as ``<name>_mask`` arrays of
:class:`SceneTensors` and as the message's per-tensor mask.
"""

from __future__ import annotations

from lilo_common.messages import codecs
from lilo_common.runtime.frames import FrameAssembler
from lilo_perception.config import PerceptionConfig
from lilo_perception.map_index import MapIndex
from lilo_perception.scene_tensors import SceneTensors, build_scene_tensors

MASK_SUFFIX = '_mask'


def scene_to_data(scene: SceneTensors, scenario_token: str, time_us: int) -> codecs.SceneTensorsData:
    arrays = scene.arrays()
    tensors = {k: v for k, v in arrays.items() if not k.endswith(MASK_SUFFIX)}
    masks = {k[: -len(MASK_SUFFIX)]: v for k, v in arrays.items() if k.endswith(MASK_SUFFIX)}
    return codecs.SceneTensorsData(scenario_token, time_us, tensors, masks)


def data_to_scene(data: codecs.SceneTensorsData) -> SceneTensors:
    """The encoder's input back from a message (the id lists are not carried)."""
    arrays = dict(data.tensors)
    arrays.update({k + MASK_SUFFIX: v for k, v in data.masks.items()})
    return SceneTensors(**arrays)


def frame_scene(index: MapIndex, frames: FrameAssembler, lights, cfg: PerceptionConfig) -> SceneTensors:
    """The scene tensors of the newest complete frame of ``frames`` (its 2 s window and route)."""
    window = frames.planner_input()
    return build_scene_tensors(
        index, window.ego_history, window.observation_history, lights, frames.route.roadblock_ids, cfg
    )
