"""Train a Stable-Baselines3 agent on Segway-v0: see segway_gym/cli/train.py or --help."""

import sys

from segway_gym.cli.train import main

if __name__ == "__main__":
    sys.exit(main())
