from segway_gym.envs.planar.env import SegwayEnv
from segway_gym.envs.planar.vector import SegwayVectorEnv
from segway_gym.envs.two_wheel.env import TwoWheelEnv
from segway_gym.envs.two_wheel.vector import TwoWheelVectorEnv

__all__ = ["SegwayEnv", "SegwayVectorEnv", "TwoWheelEnv", "TwoWheelVectorEnv"]
