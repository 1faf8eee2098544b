"""Roll out LQR on Segway-v0 from a tilted start and save rendered frames as one PNG strip.

    python examples/render_rollout.py [--out segway_rollout.png]
"""

import argparse
import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")  # no window needed for rgb_array

import gymnasium as gym
import imageio.v3 as iio
import numpy as np

import segway_gym  # noqa: F401
from segway_gym.control.planar.controllers import lqr


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", default="segway_rollout.png")
    args = parser.parse_args()
    env = gym.make("Segway-v0", render_mode="rgb_array")
    policy = lqr(env.unwrapped.task)
    obs, _ = env.reset(options={"state": [-1.0, 0.25, 0.0, 0.0]})
    frames = []
    for step in range(200):
        obs, reward, terminated, truncated, info = env.step(policy(obs))
        if step % 40 == 0:
            frames.append(env.render())
        if terminated or truncated:
            break
    env.close()
    iio.imwrite(args.out, np.concatenate(frames, axis=0))
    print(f"after {step + 1} steps: phi = {obs[1]:+.4f} rad, x = {obs[0]:+.3f} m; frames written to {args.out}")


if __name__ == "__main__":
    main()
