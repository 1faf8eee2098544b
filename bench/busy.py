"""Wall time of a command on a quiet machine and with one core kept busy beside it.

    python bench/busy.py [--repeats 2] -- COMMAND [ARGS...]
    python bench/busy.py -- python evaluate.py lqr pid --episodes 100 --out /tmp/eval

The command runs --repeats times in each condition, alternating, so that
machine noise hits both alike; the busy neighbour is a process spinning on
the last core of this process's affinity (as bench_vector.py --busy uses).
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_vector import spin  # noqa: E402


def timed(command: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(command, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("command", nargs=argparse.REMAINDER)
    args = parser.parse_args()
    command = args.command[1:] if args.command[:1] == ["--"] else args.command
    if not command:
        parser.error("give the command after --")
    times = {"quiet": [], "busy": []}
    for _ in range(args.repeats):
        times["quiet"].append(timed(command))
        neighbour = multiprocessing.Process(target=spin, args=(max(os.sched_getaffinity(0)),), daemon=True)
        neighbour.start()
        try:
            times["busy"].append(timed(command))
        finally:
            neighbour.terminate()
    quiet, busy = statistics.median(times["quiet"]), statistics.median(times["busy"])
    print(f"quiet: {quiet:.1f} s (runs {', '.join(f'{t:.1f}' for t in times['quiet'])})")
    print(f"busy:  {busy:.1f} s (runs {', '.join(f'{t:.1f}' for t in times['busy'])}), {busy / quiet:.2f}x quiet")


if __name__ == "__main__":
    main()
