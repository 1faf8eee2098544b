from segway_gym.envs.segway import SegwayEnv
from segway_gym.envs.two_wheel import TwoWheelEnv
from segway_gym.envs.two_wheel_vector import TwoWheelVectorEnv
from segway_gym.envs.vector import SegwayVectorEnv

__all__ = ["SegwayEnv", "SegwayVectorEnv", "TwoWheelEnv", "TwoWheelVectorEnv"]
