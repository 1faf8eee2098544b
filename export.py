"""Export an SB3 model's policy to .onnx, .npz or C without pickle: see segway_gym/cli/export.py or --help."""

import sys

from segway_gym.cli.export import main

if __name__ == "__main__":
    sys.exit(main())
