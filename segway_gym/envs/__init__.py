from segway_gym.envs.segway import SegwayEnv

__all__ = ["SegwayEnv"]
