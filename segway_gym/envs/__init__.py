from segway_gym.envs.segway import SegwayEnv
from segway_gym.envs.vector import SegwayVectorEnv

__all__ = ["SegwayEnv", "SegwayVectorEnv"]
