"""segway-gym: a Gymnasium environment of a Segway (wheeled inverted pendulum).

Importing this package registers ``Segway-v0`` (the perfect machine),
``SegwayRobust-v0`` (an uncertain, noisy, slow and pushed one), and two tasks that
ride it: ``SegwayVelocity-v0`` (reach and hold a commanded speed) and
``SegwayGoto-v0`` (go to a target position and stop there); and the two-wheeled
Segway on a floor, which turns by the difference of its wheel torques:
``SegwayTurn-v0`` (ride at a commanded speed and yaw rate) and ``SegwayPath-v0``
(follow a path):

>>> import gymnasium as gym
>>> import segway_gym
>>> env = gym.make("Segway-v0")
>>> robust = gym.make("SegwayRobust-v0")
>>> robust.unwrapped.task.actuator.action_delay
1
>>> ride = gym.make("SegwayVelocity-v0")
>>> ride.observation_space.shape            # the state, then the commanded speed
(5,)
>>> gym.make("SegwayPath-v0").action_space.shape   # a torque for each wheel
(2,)

The physics, its symbols and every force added to the model are explained in
``docs/physics.md``. Trained agents ship with it (:mod:`segway_gym.pretrained`).
"""

from segway_gym import pretrained
from segway_gym.envs.core.commands import CommandModel
from segway_gym.envs.core.contract import MAX_EPISODE_STEPS
from segway_gym.envs.planar.env import SegwayEnv
from segway_gym.envs.planar.reward import RewardWeights
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.envs.planar.vector import SegwayVectorEnv
from segway_gym.envs.registration import (
    ALL_ENV_IDS,
    ENV_IDS,
    GOTO_DEFAULTS,
    ROBUST_DEFAULTS,
    TWO_WHEEL_ENV_IDS,
    VELOCITY_DEFAULTS,
    register_envs,
)
from segway_gym.envs.two_wheel.env import TwoWheelEnv
from segway_gym.envs.two_wheel.task import TwoWheelTask
from segway_gym.envs.two_wheel.vector import TwoWheelVectorEnv
from segway_gym.envs.wrappers import ShapedReward, ShorterEpisodes
from segway_gym.export import ExportedPolicy
from segway_gym.sim.disturbances import ActuatorModel, MachineRandomization, PushModel, SensorModel
from segway_gym.sim.params import SegwayParams
from segway_gym.sim.two_wheel import TwoWheelParams
from segway_gym.version import __version__

__all__ = ["SegwayEnv", "SegwayVectorEnv", "SegwayParams", "SegwayTask", "RewardWeights", "ShapedReward",
           "ShorterEpisodes", "ExportedPolicy", "MachineRandomization", "SensorModel", "ActuatorModel", "PushModel",
           "CommandModel", "ALL_ENV_IDS", "ENV_IDS", "ROBUST_DEFAULTS", "VELOCITY_DEFAULTS", "GOTO_DEFAULTS",
           "MAX_EPISODE_STEPS",
           "TwoWheelParams", "TwoWheelEnv", "TwoWheelVectorEnv", "TwoWheelTask", "TWO_WHEEL_ENV_IDS", "pretrained",
           "__version__"]

register_envs()
