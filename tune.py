"""Hyperparameter search and seed sweeps on Optuna over train.py runs: see segway_gym/cli/tune.py or --help."""

import sys

if __name__ == "__main__":
    try:
        from segway_gym.cli.tune import main
    except KeyboardInterrupt:
        print("tune.py: interrupted while starting; nothing was written", file=sys.stderr)
        sys.exit(130)
    sys.exit(main())
