"""Train a Stable-Baselines3 agent on Segway-v0: see segway_gym/cli/train.py or --help."""

import signal
import sys

if __name__ == "__main__":
    # A Ctrl-C while Python imports is recorded, not raised: a library's bare except could swallow the
    # KeyboardInterrupt and the run would train on (segway_gym/rl/signals.py takes over in main).
    received = []
    previous = {sig: signal.signal(sig, lambda signum, frame: received.append(signum))
                for sig in (signal.SIGINT, signal.SIGTERM)}
    from segway_gym.cli.train import main

    for sig, handler in previous.items():
        signal.signal(sig, handler)
    if received:
        print("train.py: interrupted while starting; nothing was written", file=sys.stderr)
        sys.exit(130)
    sys.exit(main())
