"""Time per call of one policy on one observation: SB3 predict, onnxruntime, the numpy forward, compiled C; or
a planning controller's solve times per step.

    python bench/bench_latency.py runs/demo/best_model.zip [--calls 20000]
    python bench/bench_latency.py --controller mpc [--env Segway-v0] [--episodes 100]

Any train.py model: a plain MLP, a history of readings (``frame_stack``: the shells stack, the C
function takes the stack) or a recurrent one (``ppo_lstm``: each call advances its state).

The model is exported to each format in a temporary folder. "C (ctypes)" calls the
compiled function from Python, so it includes ctypes' own overhead; "C (native)"
is a C loop timing the function itself, as a controller's firmware would call it.
Each time is the median of five runs; the budget is a 100 Hz control loop's 10 ms.

With --controller, the baseline (``mpc``) runs the evaluation's episodes (the task's own starts, and on the
planar ids every other start of evaluate.py's region-of-attraction map, where it must recover) and the table
gives its solve times: the median, the 99th percentile and the worst, over the steps it planned (the steps it
handed over to LQR cost one matrix product), its fallbacks to LQR, and the real-time factor: the env's dt over
the 99th percentile of a solve.
"""

from __future__ import annotations

import argparse
import ctypes
import shutil
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

BUDGET_S = 0.010
NATIVE_MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "policy.h"
int main(int argc, char **argv) {
    long calls = argc > 1 ? atol(argv[1]) : 1000000;
    float obs[SEGWAY_POLICY_OBS_SIZE] = {0.01f, 0.02f, -0.03f, 0.04f}, action[SEGWAY_POLICY_ACTION_SIZE];
#ifdef SEGWAY_POLICY_STATE_SIZE
    float state[SEGWAY_POLICY_STATE_SIZE];
    segway_policy_reset(state);
#endif
    volatile float sink = 0.0f;
    struct timespec t0, t1;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (long i = 0; i < calls; ++i) {
        obs[0] = (float)(i % 100) * 1e-3f;  /* a new observation each call: nothing to hoist */
#ifdef SEGWAY_POLICY_STATE_SIZE
        segway_policy_step(obs, state, action);
#else
        segway_policy(obs, action);
#endif
        sink += action[0];
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    printf("%.9f\n", ((t1.tv_sec - t0.tv_sec) + (t1.tv_nsec - t0.tv_nsec) * 1e-9) / calls);
    return sink == 12345.0f;
}
"""


def per_call(function, calls: int, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        for _ in range(calls):
            function()
        times.append((time.perf_counter() - start) / calls)
    return statistics.median(times)


def controller_latency(name: str, env_id: str, episodes: int, seed: int = 0) -> None:
    """The solve-time table of the baseline ``name`` on ``env_id`` (see the module's docstring)."""
    from segway_gym.control.families import control_of
    from segway_gym.control.planar import evaluation
    from segway_gym.envs import registration
    from segway_gym.envs.registration import family_of

    kwargs = registration.env_kwargs(env_id)
    family = control_of(env_id)
    policy = family.baseline(name, kwargs, seed)
    task = family_of(env_id).task_class().from_kwargs(**kwargs)
    dt = float(task.dt)
    runs = [("the task's starts", lambda: family.evaluator(kwargs, episodes, seed)(policy))]
    if family_of(env_id).name == "planar":
        tilts, rates = evaluation.roa_axes(task)
        runs.append(("the region-of-attraction map (441 starts)",
                     lambda: evaluation.region_of_attraction(policy, kwargs, tilts[::2], rates[::2])))
    print(f"{name} on {env_id} (dt {dt * 1e3:g} ms), {episodes} episodes")
    print("| episodes | steps planned | fallbacks | solve median | p99 | worst | real-time factor |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for label, run in runs:
        run()
        stats = policy.stats
        times = np.asarray(stats.solve_times)
        p99 = float(np.percentile(times, 99)) if len(times) else float("nan")
        median = float(np.median(times)) if len(times) else float("nan")
        worst = float(times.max()) if len(times) else float("nan")
        print(f"| {label} | {stats.solves} of {stats.solves + stats.handovers} | {stats.fallbacks} | "
              f"{median * 1e3:.2f} ms | {p99 * 1e3:.2f} ms | {worst * 1e3:.2f} ms | {dt / p99:.1f}× |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("model", nargs="?", help="an SB3 model .zip in its run folder")
    parser.add_argument("--calls", type=int, default=20_000, help="calls per timing run (default 20000)")
    parser.add_argument("--controller", help="time this planning baseline instead (mpc)")
    parser.add_argument("--env", default="Segway-v0", help="its env id (default Segway-v0)")
    parser.add_argument("--episodes", type=int, default=100, help="its episodes (default 100)")
    args = parser.parse_args()
    if args.controller:
        controller_latency(args.controller, args.env, args.episodes)
        return
    if args.model is None:
        parser.error("give a model, or --controller")

    import torch

    from segway_gym.envs import registration
    from segway_gym.export import ExportedPolicy, load_policy
    from segway_gym.rl import models
    from segway_gym.rl.export import export_model

    torch.set_num_threads(1)
    folder = Path(tempfile.mkdtemp())
    for suffix in (".npz", ".onnx", ".c"):
        export_model(args.model, folder / f"policy{suffix}")
    _, env_id, env_kwargs = models.model_settings(Path(args.model), None)
    env_id = env_id or registration.DEFAULT_ENV_ID
    loaded = models.load_model(args.model, registration.env_kwargs(env_id, env_kwargs), env_id=env_id)
    exported = ExportedPolicy.load(folder / "policy.npz")
    # One observation of the env's size (a stacking policy's shell stacks it; its C function takes the stack).
    single = np.zeros(loaded.observation_size, dtype=np.float32)
    single[:4] = [0.01, 0.02, -0.03, 0.04]
    obs = single[None]
    numpy_policy, onnx_policy = load_policy(folder / "policy.npz"), load_policy(folder / "policy.onnx")
    for policy in (loaded, numpy_policy, onnx_policy):  # a history or a state for one env
        if hasattr(policy, "reset"):
            policy.reset(1)
    print(f"{args.model}: {env_id}, {exported.metadata.get('algo')}, layers "
          f"{[op['op'] for op in exported.metadata['layers']]}, state {exported.state_size} floats, "
          f"frame_stack {exported.metadata.get('frame_stack', 1)}")
    rows = [
        ("SB3 predict (torch)", per_call(lambda: loaded(single), args.calls // 4)),
        ("onnxruntime", per_call(lambda: onnx_policy(obs), args.calls)),
        ("numpy forward (.npz)", per_call(lambda: numpy_policy(single), args.calls)),
    ]
    compiler = shutil.which("cc") or shutil.which("gcc")
    if compiler:
        subprocess.run([compiler, "-std=c99", "-O2", "-shared", "-fPIC", "-o", str(folder / "policy.so"),
                        str(folder / "policy.c"), "-lm"], check=True)
        library = ctypes.CDLL(str(folder / "policy.so"))
        pointer = ctypes.POINTER(ctypes.c_float)
        stacked = np.zeros(exported.observation_size, dtype=np.float32)  # the C function's own input
        stacked[:4] = single[:4]
        out = np.zeros(exported.action_size, dtype=np.float32)
        o, a = stacked.ctypes.data_as(pointer), out.ctypes.data_as(pointer)
        if exported.state_size:
            state = np.zeros(exported.state_size, dtype=np.float32)
            s = state.ctypes.data_as(pointer)
            rows.append(("C (ctypes)", per_call(lambda: library.segway_policy_step(o, s, a), args.calls)))
        else:
            rows.append(("C (ctypes)", per_call(lambda: library.segway_policy(o, a), args.calls)))
        (folder / "main.c").write_text(NATIVE_MAIN)
        subprocess.run([compiler, "-std=c99", "-D_POSIX_C_SOURCE=199309L", "-O2", "-o", str(folder / "bench"),
                        str(folder / "main.c"), str(folder / "policy.c"), "-lm"], check=True)
        native = [float(subprocess.run([str(folder / "bench"), "1000000"], capture_output=True, text=True,
                                       check=True).stdout) for _ in range(5)]
        rows.append(("C (native)", statistics.median(native)))
    print(f"| {'policy call (one observation)':<32} | {'time per call':>14} | {'share of 10 ms':>14} |")
    print(f"|{'-' * 34}|{'-' * 15}:|{'-' * 15}:|")
    for name, seconds in rows:
        shown = f"{seconds * 1e6:.2f} µs" if seconds >= 1e-6 else f"{seconds * 1e9:.0f} ns"
        print(f"| {name:<32} | {shown:>14} | {seconds / BUDGET_S:>13.4%} |")
    shutil.rmtree(folder)


if __name__ == "__main__":
    main()
