"""segway-gym: a Gymnasium environment of a Segway (wheeled inverted pendulum).

Importing this package registers ``Segway-v0``::

    import gymnasium as gym
    import segway_gym

    env = gym.make("Segway-v0")
"""

from gymnasium.envs.registration import register, registry

from segway_gym.envs.reward import RewardWeights
from segway_gym.envs.segway import SegwayEnv
from segway_gym.envs.task import MAX_EPISODE_STEPS
from segway_gym.envs.vector import SegwayVectorEnv
from segway_gym.sim.params import SegwayParams

__version__ = "0.1.0"
__all__ = ["SegwayEnv", "SegwayVectorEnv", "SegwayParams", "RewardWeights", "__version__"]

if "Segway-v0" not in registry:
    register(
        id="Segway-v0",
        entry_point="segway_gym.envs.segway:SegwayEnv",
        vector_entry_point="segway_gym.envs.vector:SegwayVectorEnv",
        max_episode_steps=MAX_EPISODE_STEPS,
    )
