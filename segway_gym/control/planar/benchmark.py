"""An evaluation as ``segway-gym evaluate`` runs it: every policy on the same fixed-seed starts, LQR beside the
learned ones, then the region-of-attraction map, the plots and the videos.

>>> from segway_gym.control.planar.baselines import baseline
>>> results, rollouts = evaluate({"lqr": baseline("lqr", {})}, set(), "Segway-v0", {}, episodes=4, seed=0,
...                              progress=False)
>>> results["policies"]["lqr"]["success_rate"]
1.0
"""

from __future__ import annotations

from pathlib import Path

from segway_gym.control.common import add_lqr_ratios, write_gif
from segway_gym.control.planar import evaluation, reachability
from segway_gym.control.planar.baselines import BASELINES, baseline
from segway_gym.control.planar.evaluation import Rollouts
from segway_gym.control.planning import plans, solver_metrics
from segway_gym.envs.core.contract import MAX_EPISODE_STEPS
from segway_gym.envs.planar.task import SegwayTask

REFERENCE = "lqr"
"""The baseline every learned policy is scored against (its return and cost ratios)."""

def evaluate(policies: dict, model_names: set, env_id: str, env_kwargs: dict, episodes: int, seed: int,
             progress: bool = True) -> tuple[dict, dict[str, Rollouts]]:
    """``(results, rollouts)`` of ``policies`` on ``episodes`` starts drawn from ``seed``.

    The learned policies (``model_names``) and the planners (``mpc``) get their return and cost relative to LQR on
    the same starts; LQR is run for them even where it is not among ``policies`` (its rollout is then in
    ``rollouts`` only).
    ``results`` is :mod:`segway_gym.control.planar.reports`' format.
    """
    from tqdm import tqdm

    starts = evaluation.start_states(env_kwargs, episodes, seed)
    to_run = dict(policies)
    scored = set(model_names) | {name for name, policy in policies.items() if plans(policy)}
    if scored and REFERENCE not in to_run:
        to_run[REFERENCE] = baseline(REFERENCE, env_kwargs)
    rollouts, solver = {}, {}
    with tqdm(total=len(to_run) * MAX_EPISODE_STEPS, desc="episodes", unit="step", leave=False,
              disable=None if progress else True) as bar:
        for index, (name, policy) in enumerate(to_run.items()):
            bar.set_postfix_str(name)
            rollouts[name] = evaluation.rollout(policy, env_kwargs, starts, progress=bar.update, seed=seed)
            solver[name] = solver_metrics(policy)
            bar.n = (index + 1) * MAX_EPISODE_STEPS
            bar.refresh()
    metrics = {name: {**evaluation.summarize(r), **solver[name]} for name, r in rollouts.items()}
    for name in scored:
        metrics[name] = add_lqr_ratios(metrics[name], metrics[REFERENCE])
    results = {"env_id": env_id, "env_kwargs": env_kwargs, "episodes": episodes, "seed": seed,
               "policies": {name: metrics[name] for name in policies}}
    return results, rollouts


def regions_of_attraction(policies: dict, env_kwargs: dict, grid: int, max_rate: float, seed: int,
                          results: dict) -> dict:
    """Each policy's map over (phi0, phi_dot0), with the linear estimate and, where it is known for this task
    and grid, the physical limit (:mod:`segway_gym.control.planar.reachability`); their fractions go into ``results``
    (``results["roa"]`` and each policy's ``roa_fraction`` and ``roa_fraction_of_limit``)."""
    task = SegwayTask.from_kwargs(**env_kwargs)
    tilts, rates = evaluation.roa_axes(task, grid, max_rate)
    maps = {name: evaluation.region_of_attraction(policy, env_kwargs, tilts, rates, seed=seed)
            for name, policy in policies.items()}
    linear = reachability.linear_bound(task, tilts, rates)
    limit = reachability.packaged_limit(task, tilts, rates)
    results["roa"] = {"tilts": [float(tilts[0]), float(tilts[-1]), len(tilts)],
                      "tilt_rates": [float(rates[0]), float(rates[-1]), len(rates)],
                      "linear_bound_fraction": float(linear.mean()),
                      "limit_fraction": None if limit is None else limit.fraction}
    for name, covered in maps.items():
        results["policies"][name]["roa_fraction"] = float(covered.mean())
        if limit is not None:
            results["policies"][name]["roa_fraction_of_limit"] = reachability.fraction_of_limit(covered,
                                                                                                limit.recoverable)
    return {"tilts": tilts, "rates": rates, "maps": maps, "linear": linear,
            "limit": None if limit is None else limit.recoverable}


def write_plots(rollouts: dict[str, Rollouts], maps: dict, out: Path) -> list[str]:
    """trajectories.png (and tracking.png for a tracking task), returns.png, region_of_attraction.png."""
    from segway_gym.control.planar import plotting

    written = ["trajectories.png", "returns.png", "region_of_attraction.png"]
    plotting.trajectories(rollouts, episode=0, path=out / "trajectories.png")
    if next(iter(rollouts.values())).command is not None:
        plotting.tracking(rollouts, episode=0, path=out / "tracking.png")
        written.append("tracking.png")
    plotting.returns(rollouts, out / "returns.png")
    plotting.regions_of_attraction(maps["maps"], maps["tilts"], maps["rates"], out / "region_of_attraction.png",
                                   linear=maps["linear"], limit=maps["limit"])
    return written


def write_videos(policies: dict, env_kwargs: dict, start, out: Path, every: int = 4) -> list[str]:
    """A GIF of one episode from ``start`` per policy, every ``every``-th frame (25 fps at the default dt)."""
    import gymnasium as gym

    from segway_gym.envs.planar.env import SegwayEnv

    written = []
    for name, policy in policies.items():
        env = gym.wrappers.TimeLimit(SegwayEnv(render_mode="rgb_array", **env_kwargs), MAX_EPISODE_STEPS)
        obs, _ = env.reset(seed=0, options={"state": start})
        write_gif(env, obs, policy, out / f"video_{name}.gif", every)
        written.append(f"video_{name}.gif")
    return written


def suite_policies(policies: dict, specs: list[str]) -> dict:
    """The suite's policies of evaluate's ``policies`` (named from ``specs``, in order): a baseline stays its
    name, so that the suite designs it for each condition; a learned policy is used as it is."""
    return {name: (spec if spec in BASELINES else policy)
            for (name, policy), spec in zip(policies.items(), specs, strict=True)}


def robust_suite(policies: dict, base_kwargs: dict, episodes: int, seed: int, progress: bool = True) -> dict:
    """:func:`segway_gym.control.planar.suite.run_suite` over the task's own settings, with a progress bar."""
    from tqdm import tqdm

    from segway_gym.control.planar import suite

    conditions = suite.robust_conditions()
    with tqdm(total=len(conditions) * len(policies), desc="suite", leave=False,
              disable=None if progress else True) as bar:
        return suite.run_suite(policies, episodes, seed, suite.base_kwargs(base_kwargs), conditions,
                               progress=lambda text: (bar.set_postfix_str(text), bar.update()))
