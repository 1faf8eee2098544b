"""Train a Stable-Baselines3 agent on Segway-v0: see segway_gym/cli/train.py or --help."""

import sys

if __name__ == "__main__":
    try:
        from segway_gym.cli.train import main
    except KeyboardInterrupt:  # Ctrl-C while Python imports: nothing has been written yet
        print("train.py: interrupted while starting; nothing was written", file=sys.stderr)
        sys.exit(130)
    sys.exit(main())
