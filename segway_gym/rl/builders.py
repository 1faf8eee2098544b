"""What a run's config builds: its training env (batched, or SB3's vec envs with wrappers) and its model.

The training-only settings (``env_wrapper``, ``train_env_kwargs``, a sensor
``curriculum``) shape the training env; evaluations keep the task's own.
"""

from __future__ import annotations

import warnings
from pathlib import Path

from segway_gym.envs.planar.task import SegwayTask
from segway_gym.errors import ConfigError
from segway_gym.rl import runs
from segway_gym.rl.algorithms import algorithm_class
from segway_gym.rl.config import asymmetric_critic, check_batched, task_kwargs
from segway_gym.rl.curriculum import SensorCurriculum
from segway_gym.rl.folder import RunFolder
from segway_gym.rl.hyperparams import algorithm_kwargs, resolve_policy


def keep_torch_threads(config: dict) -> None:
    """Set torch's thread count to the run's (``threads``, 1 by default): at the start, and again once learn()
    has reset the training env.

    numba's OpenMP threading layer sets OpenMP's thread count to every core in its first parallel pass,
    which comes with the first batch large enough for the numba backend (a training env of 256 envs, or
    the region-of-attraction map), and torch's CPU build shares that count: from then on the training
    would run on two threads, which beside a busy core made PPO's updates ten times slower (measured: a
    128 x 64 tanh took 0.4-11 ms instead of 4 µs).
    """
    import torch

    torch.set_num_threads(config.get("threads", 1))


def training_kwargs(config: dict, env_kwargs: dict) -> dict:
    """The training env's arguments: the task's, with the config's ``train_env_kwargs`` on top."""
    return {**env_kwargs, **(config["hyperparams"].get("train_env_kwargs") or {})}


def training_curriculum(config: dict, train_kwargs: dict) -> SensorCurriculum | None:
    """The config's sensor curriculum over the training env of ``train_kwargs`` (None without one)."""
    hp = config["hyperparams"]
    if hp.get("curriculum") is None:
        return None
    try:
        return SensorCurriculum.from_spec(hp["curriculum"], SegwayTask.from_kwargs(**train_kwargs), hp["n_timesteps"])
    except (TypeError, ValueError) as error:
        message = str(error)
        raise ConfigError(message if message.startswith("curriculum") else f"curriculum: {message}") from None


def make_vec_env(config: dict, env_kwargs: dict, monitor: Path):
    """The training VecEnv of the task ``env_kwargs``, monitored into ``monitor`` (a CSV file for the batched env,
    else a folder).

    The training-only settings (``env_wrapper``: shaping and shorter episodes; the older ``train_env_kwargs``)
    go on top of the task's; evaluation keeps the task's. The batched env runs no per-env wrappers, so it takes
    the env arguments that the wrappers equal (:func:`segway_gym.envs.wrappers.as_env_kwargs`).
    """
    from stable_baselines3.common.env_util import make_vec_env as sb3_make_vec_env
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecMonitor

    from segway_gym.envs.wrappers import as_env_kwargs, wrapper_class

    hp = config["hyperparams"]
    wrappers = hp.get("env_wrapper")
    env_kwargs = training_kwargs(config, env_kwargs)
    training_curriculum(config, env_kwargs)  # a bad curriculum is refused here, before anything trains
    critic_state = asymmetric_critic(config)
    task = env_kwargs  # the task's own settings: the wrappers' below shape rewards and episodes only
    try:
        if config["vec_env"] == "batched":
            check_batched(config["env_id"], hp)
            env_kwargs = {**env_kwargs, **as_env_kwargs(wrappers)}
            from segway_gym.rl.sb3 import SegwaySB3VecEnv

            venv = SegwaySB3VecEnv(num_envs=hp["n_envs"], seed=config["seed"], env_id=config["env_id"],
                                   observe_state=critic_state, **env_kwargs)
            return filter_observations(VecMonitor(venv, filename=str(monitor)), hp, task)
        cls = {"dummy": DummyVecEnv, "subproc": SubprocVecEnv}[config["vec_env"]]
        venv = sb3_make_vec_env(config["env_id"], n_envs=hp["n_envs"], seed=config["seed"], env_kwargs=env_kwargs,
                                monitor_dir=str(monitor), vec_env_cls=cls, wrapper_class=wrapper_class(wrappers))
        return filter_observations(venv, hp, task)
    except (TypeError, ValueError) as error:  # a bad env keyword argument, raised by the env itself
        if isinstance(error, ConfigError):
            raise
        raise ConfigError(f"env settings {env_kwargs}: {error}") from None


def filter_observations(venv, hyperparams: dict, env_kwargs: dict):
    """``venv`` with its readings replaced by a Kalman filter's estimate where ``observation_filter: kalman`` asks
    for it (:class:`segway_gym.rl.sb3.KalmanObservation`, designed for the training env's task; before any
    normalisation, which then sees the estimates; with ``lqg_residual``, the agent's actions residuals on lqg's), or
    as it is."""
    if hyperparams.get("observation_filter") != "kalman":
        return venv
    from segway_gym.rl.sb3 import KalmanObservation

    return KalmanObservation(venv, env_kwargs, hyperparams.get("lqg_residual"))


def stack_frames(venv, hyperparams: dict):
    """``venv`` under SB3's VecFrameStack of ``frame_stack`` observations (RL Zoo's key, applied as RL Zoo does:
    over the normalised observations), or as it is without one: the history a policy with memory of its
    readings sees (:class:`segway_gym.rl.models.SB3Policy` stacks alike in evaluation)."""
    n_stack = hyperparams.get("frame_stack", 1)
    if n_stack <= 1:
        return venv
    from stable_baselines3.common.vec_env import VecFrameStack

    return VecFrameStack(venv, n_stack)


def build(config: dict, folder: RunFolder, segment: int, checkpoint: Path | None = None):
    """(model, venv) for a config: fresh, or from a checkpoint (statistics and replay buffer with it)."""
    from stable_baselines3.common.vec_env import VecNormalize

    hp = config["hyperparams"]
    venv = make_vec_env(config, task_kwargs(config), folder.monitor_target(segment, config["vec_env"] == "batched"))
    cls = algorithm_class(config["algo"])
    normalize = hp.get("normalize", False)
    try:
        if checkpoint is not None:
            stats = runs.vecnormalize_path(checkpoint)
            if normalize:
                if not stats.is_file():
                    raise ConfigError(f"{checkpoint}: the run normalises observations but {stats.name} is missing")
                venv = VecNormalize.load(str(stats), venv)
            venv = stack_frames(venv, hp)
            model = cls.load(checkpoint, env=venv, device=config["device"])
            buffer = runs.replay_buffer_path(checkpoint)
            if hasattr(model, "load_replay_buffer"):
                if buffer.is_file():
                    model.load_replay_buffer(buffer)
                else:
                    warnings.warn(f"{checkpoint.name} has no replay buffer beside it: {config['algo'].upper()} "
                                  f"resumes with an empty one", stacklevel=2)
            return model, venv
        kwargs = algorithm_kwargs(hp, config["algo"])
        if normalize:
            venv = VecNormalize(venv, gamma=kwargs.get("gamma", 0.99), **(normalize if isinstance(normalize, dict)
                                                                          else {}))
        venv = stack_frames(venv, hp)
        policy = resolve_policy(hp["policy"], config["algo"], normalize)
        if asymmetric_critic(config):  # the actor reads the sensors, the leading columns; the critic all
            from segway_gym.rl.asymmetric import state_size

            kwargs["policy_kwargs"] = {**kwargs.get("policy_kwargs", {}),
                                       "actor_observation_size": venv.observation_space.shape[0]
                                       - state_size(config["env_id"])}
        model = cls(policy, venv, seed=config["seed"], device=config["device"],
                    tensorboard_log=str(folder.path / runs.TENSORBOARD), verbose=0, **kwargs)
        return model, venv
    except ConfigError:
        venv.close()
        raise
    except (TypeError, ValueError, AssertionError) as error:  # how SB3 and the policies refuse their arguments
        venv.close()
        if checkpoint is not None:
            raise
        raise ConfigError(f"{config['algo'].upper()} with these hyperparameters: {error}".replace("\n", " ")) from None

