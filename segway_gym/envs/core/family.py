"""A model family: one machine that segway-gym simulates, as one record looked up by env id.

Each family (the planar Segway on a track, the two-wheeled one on a floor) names
its registered ids with their arguments, the classes that simulate it and what
the layers above may ask of it. Training, evaluation and the command line ask
the family of an id (:func:`segway_gym.envs.registration.family_of`), never the
id's spelling; a new machine is one more record in
:data:`segway_gym.envs.registration.FAMILIES` (and its control side in
:mod:`segway_gym.control.families`).

>>> from segway_gym.envs.registration import family_of
>>> family = family_of("SegwayPath-v0")
>>> family.name, family.state_names[:3]
('two_wheel', ('x', 'y', 'heading'))
>>> family.batch_class().__name__
'TwoWheelVectorEnv'
>>> family_of("Segway-v0").ids
('Segway-v0', 'SegwayRobust-v0', 'SegwayVelocity-v0', 'SegwayGoto-v0')
"""

from __future__ import annotations

import dataclasses
import importlib
from collections.abc import Mapping


def load(entry_point: str):
    """The object a ``"module:name"`` entry point of this package names (imported on first use: the classes of
    a family are imported only by what uses them)."""
    module, _, name = entry_point.partition(":")
    return getattr(importlib.import_module(module), name)


@dataclasses.dataclass(frozen=True)
class Family:
    """One machine and its registered ids.

    * ``name``: what the layers above key their own parts by (``"planar"``, ``"two_wheel"``);
    * ``defaults``: each registered id and the keyword arguments it registers;
    * ``env``, ``batch``, ``task``: the entry points (``"module:Class"``) of its single env, its native batch
      and its task (the validated, frozen description the env is built from);
    * ``state_names``: the true state's components, in the order the env keeps them;
    * ``evaluations``: the training run's extra evaluations it serves (``eval_roa``, ``eval_conditions``,
      ``curriculum``), which a config naming them on another family is refused;
    * ``observation_filter``: whether its sensors have a designed observation filter (``observation_filter:
      kalman``);
    * ``batch_wrappers``: whether its batch equals the env_wrapper entries a config may name (``ShapedReward``,
      ``ShorterEpisodes``);
    * ``env_backends``: the single env's ``backend`` argument's values, first the default (none: the single env
      has one way to step). Every batch has :data:`segway_gym.envs.core.backends.BACKENDS`.
    """

    name: str
    defaults: Mapping[str, Mapping]
    env: str
    batch: str
    task: str
    state_names: tuple[str, ...]
    evaluations: frozenset[str] = frozenset()
    observation_filter: bool = False
    batch_wrappers: bool = False
    env_backends: tuple[str, ...] = ()

    @property
    def ids(self) -> tuple[str, ...]:
        """Its registered env ids, in registration order."""
        return tuple(self.defaults)

    def env_class(self) -> type:
        return load(self.env)

    def batch_class(self) -> type:
        return load(self.batch)

    def task_class(self) -> type:
        return load(self.task)
