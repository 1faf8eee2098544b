"""A run's configuration: built from train.py's options, replayed from a run's config.yml, and checked.

The configuration is all a run needs to be reproduced: the algorithm, the env id
and its arguments, the seed, the vec env, the device and threads, the checked
hyperparameters, and where it came from (the package version, the commit, the
command line). ``train.py --hyperparams RUN/config.yml`` replays it.
"""

from __future__ import annotations

import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import Any

from segway_gym.envs.registration import DEFAULT_ENV_ID
from segway_gym.errors import ConfigError
from segway_gym.rl.algorithms import ALGORITHMS
from segway_gym.rl.hyperparams import complete, load_hyperparams, parse_overrides, positive_int, read_yaml
from segway_gym.sim.validation import seed

VEC_ENVS = ("batched", "dummy", "subproc")
"""How a run steps its training envs: one SegwayVectorEnv (no subprocesses), or SB3's DummyVecEnv or SubprocVecEnv."""
MAX_THREADS = 1024
RUN_DEFAULTS = {"seed": 0, "vec_env": "batched", "device": "cpu", "threads": 1}
"""A run's own settings beside its hyperparameters, where the options or the config leave them out."""


def check_seed(value, name: str = "--seed") -> int:
    """``value`` as a seed numpy and SB3 take, or a one-line ConfigError naming ``name``."""
    try:
        return seed(name, value)
    except ValueError as error:
        raise ConfigError(str(error)) from None


TRAINING_DEVICES = ("cpu", "cuda")
"""The kinds of device a run trains on (``cuda:N`` picks a GPU), or ``auto``: SB3's, the GPU when there is one."""


def check_device(value, name: str = "--device") -> str:
    """A device a run can train on: ``cpu``, ``cuda`` (``cuda:1``...) where torch sees that GPU, or ``auto``; a
    one-line ConfigError otherwise (torch knows more kinds, such as ``meta`` or ``mps``, that SB3 cannot train on,
    and ``cuda`` without a GPU would train on the CPU and record cuda)."""
    if not isinstance(value, str) or not value:
        raise ConfigError(f"{name} must be a device name such as cpu, cuda or auto, got {value!r}")
    if value == "auto":
        return value
    import torch

    try:
        device = torch.device(value)
    except (RuntimeError, ValueError) as error:
        raise ConfigError(f"{name} {value!r}: not a device torch knows ({str(error).splitlines()[0]})") from None
    if device.type not in TRAINING_DEVICES:
        raise ConfigError(f"{name} {value!r}: a run trains on {' or '.join(TRAINING_DEVICES)} (or auto), not "
                          f"{device.type}")
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0 or (device.index or 0) >= count:
            found = f"{count} GPU{'s' if count != 1 else ''}" if count else "no GPU"
            raise ConfigError(f"{name} {value!r}: torch sees {found} here (a CPU build of torch, or no driver); "
                              f"use --device cpu")
    return value


def check_settings(settings: dict, where: str = "--") -> dict:
    """A run's seed, vec env, device and torch threads (defaults filled in), each checked: a one-line ConfigError
    naming it, as an option (``where="--"``) or as a key of a config file (``where="FILE: "``)."""
    settings = {**RUN_DEFAULTS, **{key: value for key, value in settings.items() if value is not None}}
    option = (lambda key: f"--{key.replace('_', '-')}") if where == "--" else (lambda key: f"{where}{key}")
    check_seed(settings["seed"], option("seed"))
    if settings["vec_env"] not in VEC_ENVS:
        raise ConfigError(f"{option('vec_env')} must be one of {', '.join(VEC_ENVS)}, got {settings['vec_env']!r}")
    check_device(settings["device"], option("device"))
    threads = settings["threads"]
    if isinstance(threads, bool) or not isinstance(threads, int) or not 1 <= threads <= MAX_THREADS:
        raise ConfigError(f"{option('threads')} must be a positive integer (at most {MAX_THREADS}), got {threads!r}")
    return settings


def new_config(algo: str | None, env_id: str | None, env_kwargs: list[str], seed: int | None, vec_env: str | None,
               device: str | None, threads: int | None, hyperparams_path: Path | None, overrides: list[str],
               timesteps: int | None = None, n_envs: int | None = None, eval_freq: int | None = None,
               eval_episodes: int | None = None, command: str = "",
               edit: Callable[[dict], None] | None = None) -> dict:
    """The full, reproducible configuration of a new run from train.py's options.

    ``hyperparams_path`` is a hyperparameter file keyed by env id, or a run's own
    config.yml: then the run is replayed (its algorithm, env, env settings, seed
    and hyperparameters), with whatever the options give on top. ``edit`` changes the checked
    hyperparameters in place before they are checked again (tune.py's sampled values). None for ``seed``,
    ``vec_env``, ``device`` or ``threads`` takes the replayed run's, else :data:`RUN_DEFAULTS`; every value is
    checked before anything is built (a one-line ConfigError).
    """
    import gymnasium as gym

    from segway_gym.version import __version__

    replayed = replay_source(hyperparams_path) if hyperparams_path is not None else None
    if replayed is not None:
        if algo is not None and algo != replayed["algo"]:
            raise ConfigError(f"--hyperparams {hyperparams_path}: that run used {replayed['algo']}, not --algo {algo}")
        algo, env_id = replayed["algo"], env_id or replayed["env_id"]
        seed = replayed["seed"] if seed is None else seed
        hyperparams = dict(replayed["hyperparams"])
        base_env_kwargs = dict(replayed.get("env_kwargs") or {})
    else:
        if algo is None:
            raise ConfigError("--algo is required (or --resume DIR, or --hyperparams RUN/config.yml)")
        env_id = env_id or DEFAULT_ENV_ID
        if env_id not in gym.registry:
            raise ConfigError(f"unknown env id {env_id!r}")
        hyperparams = load_hyperparams(algo, env_id, hyperparams_path)
        base_env_kwargs = {}
    hyperparams.update(parse_overrides(overrides))
    # RL Zoo's env_kwargs are the task's, for training and evaluation alike: they join the run's env settings.
    base_env_kwargs = {**(hyperparams.pop("env_kwargs", None) or {}), **base_env_kwargs}
    for key, value in (("n_timesteps", timesteps), ("n_envs", n_envs), ("eval_freq", eval_freq),
                       ("eval_episodes", eval_episodes)):
        if value is not None:
            hyperparams[key] = value
    settings = check_settings({"seed": seed, "vec_env": vec_env, "device": device, "threads": threads})
    hyperparams = complete(hyperparams, algo)
    if edit is not None:
        edit(hyperparams)
        hyperparams = complete(hyperparams, algo)
    if settings["vec_env"] == "batched":
        check_batched(env_id, hyperparams)
    config = {
        "algo": algo,
        "env_id": env_id,
        "env_kwargs": {**base_env_kwargs, **parse_overrides(env_kwargs, "--env-kwargs")},
        **settings,
        "hyperparams": hyperparams,
        "segway_gym_version": __version__,
        "commit": source_commit(),
        "command": command,
    }
    check_task(config)
    return config


def asymmetric_critic(config: dict) -> bool:
    """Whether the run's policy has a critic that sees the true state (:mod:`segway_gym.rl.asymmetric`), which the
    batched training env then appends; ConfigError where it cannot be had."""
    from segway_gym.rl.hyperparams import resolve_policy

    hp = config["hyperparams"]
    if "Asymmetric" not in str(hp.get("policy", "")):  # only these names resolve to one (no torch import else)
        return False
    from segway_gym.rl.asymmetric import is_asymmetric

    if not is_asymmetric(resolve_policy(hp["policy"], config["algo"], hp.get("normalize", False))):
        return False
    if config.get("vec_env", "batched") != "batched":
        raise ConfigError(f"policy {hp['policy']}: its critic reads the true state, which only --vec-env batched "
                          f"appends to the observations")
    if hp.get("frame_stack", 1) > 1:
        raise ConfigError(f"policy {hp['policy']}: an asymmetric critic does not take frame_stack")
    return True


EXTRA_EVALUATIONS = ("eval_roa", "eval_conditions", "curriculum")
"""The training run's evaluations beyond the fixed episodes, which only some families serve
(:attr:`segway_gym.envs.core.family.Family.evaluations`)."""


def check_task(config: dict) -> None:
    """The run's task (a registered id's, with the run's env settings) validated as the env will: a one-line
    ConfigError before anything is built. Ids other than segway-gym's are left to their envs. The two-wheeled
    ids have none of the planar evaluations' extras (the region of attraction, the robustness conditions, the
    sensor curriculum): asking for one is refused here too."""
    from segway_gym.envs.registration import ALL_ENV_IDS, family_of

    hp = config["hyperparams"]
    family = family_of(config["env_id"]) if config["env_id"] in ALL_ENV_IDS else None
    if hp.get("observation_filter") and not (family and family.observation_filter):
        raise ConfigError(f"observation_filter: the filter is designed for the planar tasks' sensors, not "
                          f"{config['env_id']}'s")
    if hp.get("observation_filter") and hp.get("frame_stack", 1) > 1:
        raise ConfigError("observation_filter with frame_stack: the filter already remembers the readings; stack "
                          "one or the other")
    if hp.get("observation_filter") and hp.get("curriculum"):
        raise ConfigError("observation_filter with a curriculum: the filter is designed for the training env's "
                          "sensor, which a curriculum changes")
    if family is None:
        return
    try:
        family.task_class().from_kwargs(**task_kwargs(config))
    except (TypeError, ValueError) as error:
        raise ConfigError(f"env settings: {error}") from None
    asymmetric_critic(config)  # refused here, before a folder is made, where it cannot be had
    missing = [key for key in EXTRA_EVALUATIONS if hp.get(key) and key not in family.evaluations]
    if missing:
        raise ConfigError(f"{', '.join(missing)}: the planar envs' evaluations; {config['env_id']} has none of them "
                          f"yet")


def source_commit() -> str:
    """The commit of the checkout this package runs from, with ``-dirty`` when it has uncommitted changes;
    ``unknown`` for an installed package (no checkout of its own)."""
    root = Path(__file__).resolve().parent.parent.parent  # the checkout of an editable install
    if not (root / ".git").exists():  # not a checkout (site-packages may sit inside someone else's)
        return "unknown"
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], cwd=root, capture_output=True, text=True,
                              check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=root,
                               capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return f"{head}-dirty" if dirty else head


def replay_source(path: Path) -> dict | None:
    """A run's config.yml as the source of a replay, or None when ``path`` is an ordinary hyperparameter file."""
    data = read_yaml(path, "hyperparameter file")
    if isinstance(data, dict) and "hyperparams" in data and "algo" in data:
        return check_config(data, Path(path))
    return None


def check_config(config: Any, path: Path) -> dict:
    """A run's config, or a one-line ConfigError saying what it lacks."""
    if not isinstance(config, dict):
        raise ConfigError(f"{path}: a run's config must be a mapping, got {type(config).__name__}")
    for key, kind in (("algo", str), ("env_id", str), ("hyperparams", dict)):
        if not isinstance(config.get(key), kind):
            raise ConfigError(f"{path}: a run's config needs {key!r} ({kind.__name__}), got {config.get(key)!r}")
    if config["algo"] not in ALGORITHMS:
        raise ConfigError(f"{path}: unknown algorithm {config['algo']!r}")
    import gymnasium as gym

    # Gymnasium imports the module an id names before its ':' ("evil:Segway-v0"): an id from a file must be
    # registered already, so that nothing a config says is imported.
    if config["env_id"] not in gym.registry:
        raise ConfigError(f"{path}: env_id {config['env_id']!r} is not a registered env id (a run's config names "
                          f"one as train.py wrote it; an id with a module before ':' would import that module)")
    if not isinstance(config.get("env_kwargs") or {}, dict):
        raise ConfigError(f"{path}: env_kwargs must be a mapping, got {config['env_kwargs']!r}")
    config = {"env_kwargs": {}, **config}
    config.update(check_settings({key: config.get(key) for key in RUN_DEFAULTS}, f"{path}: "))
    config["hyperparams"] = complete(config["hyperparams"], config["algo"])
    return config


def check_batched(env_id: str, hyperparams: dict) -> None:
    """What ``--vec-env batched`` needs: a registered Segway id, and env_wrapper entries the batch can equal
    (``ShapedReward``, ``ShorterEpisodes``; none for a two-wheeled id); ConfigError naming the way out otherwise."""
    from segway_gym.envs.registration import ALL_ENV_IDS, family_of
    from segway_gym.envs.wrappers import as_env_kwargs

    if env_id not in ALL_ENV_IDS:
        raise ConfigError(f"--vec-env batched serves {', '.join(ALL_ENV_IDS)}; use --vec-env dummy or subproc for "
                          f"{env_id}")
    if hyperparams.get("env_wrapper") and not family_of(env_id).batch_wrappers:
        raise ConfigError(f"--vec-env batched runs {env_id} without wrappers (its env_wrapper entries are the planar "
                          f"envs'); use --vec-env dummy or subproc")
    try:
        as_env_kwargs(hyperparams.get("env_wrapper"))
    except ValueError as error:
        raise ConfigError(str(error)) from None


RESUMABLE = ("timesteps", "threads", "device")
"""What a resumed run may change: how far it trains (``--timesteps``), and how this process computes (torch
threads, device). Everything else is the run's config.yml, which a resume continues."""


def resumed_config(config: dict, options: dict, path: Path) -> dict:
    """The config of a run that ``--resume`` continues, with what ``options`` may change applied.

    ``options`` holds train.py's options by name (None, or [] where not given). An option that gives what the
    run already has is fine; one that would change the run itself (its algorithm, env, seed, hyperparameters,
    evaluations...) is a one-line ConfigError naming each: a resume continues the run as it was configured.
    """
    hp = config["hyperparams"]
    differs = []

    def compare(option: str, given, recorded) -> None:
        if given is not None and given != [] and given != recorded:
            differs.append(f"{option} {given} (the run has {recorded})")

    compare("--algo", options.get("algo"), config["algo"])
    compare("--env", options.get("env"), config["env_id"])
    compare("--seed", options.get("seed"), config["seed"])
    compare("--vec-env", options.get("vec_env"), config["vec_env"])
    compare("--n-envs", options.get("n_envs"), hp["n_envs"])
    compare("--eval-freq", options.get("eval_freq"), hp["eval_freq"])
    compare("--eval-episodes", options.get("eval_episodes"), hp["eval_episodes"])
    for key, value in parse_overrides(options.get("env_kwargs") or [], "--env-kwargs").items():
        compare(f"--env-kwargs {key}:", value, config["env_kwargs"].get(key))
    for key, value in parse_overrides(options.get("set") or []).items():
        compare(f"--set {key}:", value, hp.get(key))
    if options.get("hyperparams") is not None:
        differs.append(f"--hyperparams {options['hyperparams']}")
    if options.get("out") is not None and Path(options["out"]).resolve() != Path(path).resolve():
        differs.append(f"--out {options['out']}")
    if differs:
        raise ConfigError(f"--resume {path} continues the run as its {Path(path).name}/config.yml says; it cannot "
                          f"change {'; '.join(differs)} (a resume may change only --timesteps, --threads and "
                          f"--device)")
    config = dict(config)
    if options.get("timesteps") is not None:
        config["hyperparams"] = {**hp, "n_timesteps": positive_int("--timesteps", options["timesteps"])}
    for key in ("threads", "device"):
        if options.get(key) is not None:
            config[key] = options[key]
    config.update(check_settings({key: config[key] for key in RUN_DEFAULTS}))
    return config


def task_kwargs(config: dict) -> dict:
    """The evaluation task of a run: its env id's registered arguments with the run's env_kwargs on top."""
    from segway_gym.envs import registration

    if config["env_id"] in registration.ALL_ENV_IDS:
        return registration.env_kwargs(config["env_id"], config["env_kwargs"])
    return dict(config["env_kwargs"])

