"""Benchmark policies on Segway-v0 against LQR: see segway_gym/cli/evaluate.py or --help."""

import sys

from segway_gym.cli.evaluate import main

if __name__ == "__main__":
    sys.exit(main())
