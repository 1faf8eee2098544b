"""Loading SB3 models written by train.py or RL Baselines3 Zoo as batch policies, with their VecNormalize statistics.

A model's algorithm comes from its run folder's ``config.yml`` (or ``algo=``),
its VecNormalize statistics from the same folder when there are any
(:mod:`segway_gym.rl.runs` knows both layouts).

SB3 ``.zip`` files hold pickled Python objects, and SB3's own ``load`` unpickles
them: a crafted file runs its code. :func:`load_model` reads none of them by
default: the policy is built from the run's ``config.yml`` (only classes of the
packages :data:`segway_gym.sim.validation.IMPORTABLE` names) and the spaces the
zip's JSON states, its weights are read with ``torch.load(weights_only=True)``,
and the VecNormalize statistics from the arrays train.py writes beside their
pickle (:mod:`segway_gym.rl.normalization`). ``trust_pickle=True`` (the command
lines' ``--trust-pickle``) loads with SB3 and pickle instead: for models without
a run folder or with pickled statistics only (an RL Zoo run that normalises),
and only for files you trust.
"""

from __future__ import annotations

import io
import json
import warnings
import zipfile
from pathlib import Path

import numpy as np

from segway_gym.errors import PolicyError
from segway_gym.rl import runs
from segway_gym.rl.algorithms import actor_columns, algorithm_class, is_recurrent
from segway_gym.rl.hyperparams import parse_python_dict

TRUST_HINT = "pass --trust-pickle to load it with SB3's pickle, if you trust the file"


class SB3Policy:
    """An SB3 policy (or a model's) as a batch policy: normalised observations, deterministic actions.

    With ``frame_stack`` > 1 (a run trained under VecFrameStack) it keeps the last observations of each env, as
    the training env stacked them (:class:`segway_gym.export.history.StackedObservations`, after the
    normalisation); a recurrent policy (``ppo_lstm``) keeps each env's LSTM state, as RecurrentPPO's ``predict``
    takes it, from the zeros of an episode's start. ``reset(num_envs)`` starts new histories and states, as the
    evaluation does for every batch of episodes (a batch of another size than the last starts them too).

    A memoryless policy acts through its actor as arrays (:func:`segway_gym.rl.actor.from_sb3`, equal to
    ``predict`` to float32 rounding, as the exports are): a numpy forward pass costs a fraction of SB3's
    ``predict`` on the few envs of an evaluation. It is a snapshot of the weights as they are when this is made.
    """

    def __init__(self, policy, obs_normalizer=None, frame_stack: int = 1):
        from segway_gym.export.history import StackedObservations

        self.policy = getattr(policy, "policy", policy)  # a model's policy, or the policy itself
        self.obs_normalizer = obs_normalizer
        self.frame_stack = int(frame_stack)
        # The leading columns of each observation it was trained on.
        self.observation_size = int(self.policy.observation_space.shape[0]) // self.frame_stack
        self.history = StackedObservations(self.frame_stack, self.observation_size) if self.frame_stack > 1 else None
        self.recurrent = is_recurrent(self.policy)
        # An asymmetric critic's policy observes the sensors and the true state; its actor reads only the sensors,
        # so the state columns are zeros here (the critic's value is not used to act).
        self.actor_size = actor_columns(self.policy)
        self.padding = int(self.policy.observation_space.shape[0]) - self.actor_size if not self.history else 0
        if self.padding:
            self.observation_size = self.actor_size
        self._lstm_state = None
        self._episode_start = np.ones(0, dtype=bool)
        self._actor = None
        if not self.recurrent and self.history is None:
            from segway_gym.export import ExportError
            from segway_gym.rl.actor import from_sb3

            try:
                self._actor = from_sb3(self.policy, obs_normalizer)
            except ExportError:  # a policy export cannot write acts through predict
                pass

    def reset(self, num_envs: int) -> None:
        if self.history is not None:
            self.history.reset(num_envs)
        self._lstm_state, self._episode_start = None, np.ones(num_envs, dtype=bool)

    def __call__(self, observation) -> np.ndarray:
        obs = np.asarray(observation, dtype=np.float32)
        if self._actor is not None:
            return np.clip(self._actor(obs[..., :self.actor_size]), -1.0, 1.0)
        single = obs.ndim == 1
        if self.padding:
            sensors = obs[..., :self.actor_size]
            obs = np.concatenate([sensors, np.zeros((*sensors.shape[:-1], self.padding), np.float32)], axis=-1)
        if self.obs_normalizer is not None:
            obs = self.obs_normalizer.normalize_obs(obs)
        if self.history is not None:
            obs = self.history.push(np.atleast_2d(obs)[:, :self.observation_size])
            obs = obs[0] if single else obs
        if not self.recurrent:
            action, _ = self.policy.predict(obs, deterministic=True)
            return np.clip(action, -1.0, 1.0)
        batch = np.atleast_2d(obs)
        if len(self._episode_start) != len(batch):
            self.reset(len(batch))
        action, self._lstm_state = self.policy.predict(batch, state=self._lstm_state,
                                                       episode_start=self._episode_start, deterministic=True)
        self._episode_start = np.zeros(len(batch), dtype=bool)
        action = np.clip(action, -1.0, 1.0)
        return action[0] if single else action


def zip_algorithm(path: Path) -> str | None:
    """The algorithm an SB3 zip was saved by, from the hyperparameters its ``data`` entry holds (no unpickling):
    RecurrentPPO's policy class comes from sb3-contrib's recurrent module (its text, not the pickle), TD3 has a
    policy delay, SAC a target entropy, PPO epochs, A2C a rollout buffer without them."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
        keys = set(data)
    except (OSError, KeyError, ValueError, TypeError, RecursionError, zipfile.BadZipFile):
        return None
    policy_class = data.get("policy_class") if isinstance(data, dict) else None
    if isinstance(policy_class, dict) and policy_class.get("__module__") == "sb3_contrib.common.recurrent.policies":
        return "ppo_lstm"
    for key, algo in (("policy_delay", "td3"), ("target_entropy", "sac"), ("n_epochs", "ppo"),
                      ("rollout_buffer_class", "a2c")):
        if key in keys:
            return algo
    return None


def model_settings(path: Path, algo: str | None) -> tuple[str, str | None, dict]:
    """The algorithm, env id and env kwargs of a model, from its run folder (its own or, for a checkpoint,
    the one above) and the zip itself; ``algo`` must agree with what saved the zip. Env id None if unknown."""
    path = check_model_file(path)
    run_dir = runs.find_run_dir(path)
    config = (runs.load_config(run_dir) if run_dir is not None else None) or {}
    saved = zip_algorithm(path)
    if algo is not None and saved is not None and algo.lower() != saved:
        raise PolicyError(f"{path}: saved by {saved.upper()}, not {algo.upper()} (--algo {algo})")
    algo = algo or config.get("algo") or saved
    if not algo:
        raise PolicyError(f"{path}: neither the zip nor a {runs.CONFIG} beside it names the algorithm; pass --algo")
    return str(algo).lower(), config.get("env_id"), dict(config.get("env_kwargs") or {})


def normalises_observations(path: Path) -> bool:
    """Whether the model's run trained on VecNormalize'd observations (so it needs their statistics)."""
    run_dir = runs.find_run_dir(path)
    config = (runs.load_config(run_dir) if run_dir is not None else None) or {}
    normalize = (config.get("hyperparams") or {}).get("normalize", False)
    if isinstance(normalize, str):  # RL Zoo's "dict(norm_obs=..., ...)"
        normalize = parse_python_dict(normalize, "normalize")
    return bool(normalize.get("norm_obs", True) if isinstance(normalize, dict) else normalize)


def check_model_file(path: str | Path) -> Path:
    """``path`` if it is a readable SB3 zip, else PolicyError (nothing is unpickled here)."""
    path = Path(path)
    if not path.is_file():
        raise PolicyError(f"{path}: no such model file")
    if not zipfile.is_zipfile(path):
        raise PolicyError(f"{path}: not an SB3 model (not a zip file)")
    with zipfile.ZipFile(path) as archive:
        if "data" not in archive.namelist():
            raise PolicyError(f"{path}: not an SB3 model (no 'data' entry in the zip)")
    return path


def run_config(path: Path) -> dict | None:
    """The config of the run a model belongs to (train.py's or RL Zoo's), or None without a run folder."""
    run_dir = runs.find_run_dir(path)
    return runs.load_config(run_dir) if run_dir is not None else None


def load_model(path: str | Path, env_kwargs: dict, algo: str | None = None, trust_pickle: bool = False,
               env_id: str | None = None) -> SB3Policy:
    """An SB3 model and its own VecNormalize statistics as a batch policy, its spaces checked against the env:
    the task ``env_kwargs`` of ``env_id``'s family (planar by default, or two-wheeled).

    By default nothing is unpickled (the module docstring says how); ``trust_pickle`` loads with SB3 instead.
    PolicyError, naming the file, for what cannot be loaded that way.
    """
    path = check_model_file(path)
    algo, _, _ = model_settings(path, algo)
    config = run_config(path)
    normalises = normalises_observations(path)
    from segway_gym.rl.sb3 import SegwaySB3VecEnv

    probe = SegwaySB3VecEnv(num_envs=1, env_id=env_id, **env_kwargs)
    data = zip_json(path)
    frame_stack = int(((config or {}).get("hyperparams") or {}).get("frame_stack", 1) or 1)
    state_columns = critic_state_columns(config)
    check_spaces(path, box_of(data.get("observation_space"), "observation space", path),
                 box_of(data.get("action_space"), "action space", path), probe, frame_stack,
                 state_columns)  # before loading
    if trust_pickle:
        policy, normalizer = _load_with_pickle(path, algo, config, normalises, probe)
    else:
        if config is None:
            raise PolicyError(f"{path}: no run folder beside it says how its policy was built, and reading the "
                              f"zip's settings would unpickle them; {TRUST_HINT}")
        policy = build_policy(path, algo, config, state_columns)
        normalizer = None
        if normalises:
            arrays = runs.vecnormalize_for(path).with_suffix(".npz")
            if not arrays.is_file():
                pickled = runs.vecnormalize_for(path)
                if pickled.is_file():
                    raise PolicyError(f"{path}: its run normalises observations and keeps the statistics as a "
                                      f"pickle only ({pickled.name}); {TRUST_HINT}")
                raise PolicyError(f"{path}: its run normalises observations, but {arrays.name} is missing beside "
                                  f"it; without it the model would see raw observations")
            from segway_gym.rl import normalization

            normalizer = normalization.load(arrays)
    check_spaces(path, policy.observation_space, policy.action_space, probe, frame_stack, state_columns)
    return run_policy(SB3Policy(policy, normalizer, frame_stack), (config or {}).get("hyperparams"), env_kwargs)


def run_policy(policy: SB3Policy, hyperparams: dict | None, env_kwargs: dict):
    """``policy`` as its run acts: behind a Kalman filter designed for ``env_kwargs``'s task where the run was
    trained with ``observation_filter: kalman`` (:class:`segway_gym.control.planar.estimation.FilteredPolicy`, which
    the evaluations design anew for each condition they run; a residual on lqg's action with ``lqg_residual``), else
    as it is."""
    if (hyperparams or {}).get("observation_filter") != "kalman":
        return policy
    from segway_gym.control.common import designed_for
    from segway_gym.control.planar.estimation import FilteredPolicy

    return FilteredPolicy(policy, designed_for(env_kwargs), residual_scale=hyperparams.get("lqg_residual"))


def critic_state_columns(config: dict | None) -> int:
    """How many columns of true state the run's training env appended for an asymmetric critic
    (:mod:`segway_gym.rl.asymmetric`): 0 for any other policy, or without a run config."""
    from segway_gym.errors import ConfigError
    from segway_gym.rl.config import asymmetric_critic

    try:
        if config is None or not asymmetric_critic({"algo": "ppo", **config}):
            return 0
    except (ConfigError, KeyError):
        return 0  # the loader refuses the config itself, naming what is wrong
    from segway_gym.rl.asymmetric import state_size

    return state_size(config.get("env_id"))


def check_spaces(path: Path, observation_space, action_space, env, frame_stack: int = 1,
                 state_columns: int = 0) -> None:
    """A model's spaces against the env's: it may read the first columns of a longer observation, not more (of
    each of the ``frame_stack`` observations a stacking model reads at once; an asymmetric critic's model also
    observed ``state_columns`` of true state after the sensors, which its actor does not read)."""
    size, env_size = observation_space.shape, env.observation_space.shape
    if state_columns and len(size) == 1:
        size = (size[0] - state_columns,)
    if frame_stack > 1:
        if len(size) != 1 or size[0] != frame_stack * env_size[0]:
            raise PolicyError(f"{path}: the model observes shape {size}, {frame_stack} stacked observations of the "
                              f"env's {env_size} would be ({frame_stack * env_size[0]},)")
        size = env_size
    if len(size) != 1 or not 4 <= size[0] <= env_size[0] or (action_space.shape == (2,) and size != env_size):
        raise PolicyError(f"{path}: the model observes shape {size}, the env gives {env_size} "
                          f"(a model may read the first columns of a longer observation, not more)")
    if action_space.shape != env.action_space.shape:
        raise PolicyError(f"{path}: the model acts with shape {action_space.shape}, "
                          f"the env takes {env.action_space.shape}")


def _load_with_pickle(path: Path, algo: str, config: dict | None, normalises: bool, probe):
    """SB3's own load of the zip and of the pickled VecNormalize statistics (``--trust-pickle``)."""
    stats = runs.vecnormalize_for(path)
    if normalises and not stats.is_file():
        raise PolicyError(f"{path}: its run normalises observations, but {stats.name} is missing beside it; "
                          f"without it the model would see raw observations")
    if config is None:
        warnings.warn(f"{path}: no run folder beside it: how its run normalised observations is unknown, and it "
                      f"sees them as the env gives them", stacklevel=3)
    try:
        model = algorithm_class(algo).load(path, device="cpu")
    except Exception as error:  # SB3 raises many kinds for a damaged or foreign file
        raise PolicyError(
            f"{path}: cannot be loaded as a {algo.upper()} model ({type(error).__name__}: {error})") from None
    normalizer = None
    if stats.is_file() and (normalises or config is None):  # a run that says it does not normalise: not read
        from stable_baselines3.common.vec_env import VecNormalize

        try:
            normalizer = VecNormalize.load(str(stats), probe)
        except Exception as error:
            raise PolicyError(f"{stats}: cannot be loaded as VecNormalize statistics ({error})") from None
        normalizer.training = False
        normalizer.norm_reward = False
    return model.policy, normalizer


def zip_json(path: Path) -> dict:
    """The zip's ``data`` entry as plain JSON: SB3's pickled values stay base64 text, never unpickled."""
    try:
        with zipfile.ZipFile(path) as archive:
            data = json.loads(archive.read("data"))
    except (OSError, KeyError, ValueError, RecursionError, zipfile.BadZipFile) as error:
        raise PolicyError(f"{path}: not an SB3 model ({type(error).__name__}: {error})") from None
    if not isinstance(data, dict):
        raise PolicyError(f"{path}: not an SB3 model (its data is not a mapping)")
    return data


def box_of(entry, what: str, path: Path):
    """A gymnasium Box from the readable part of SB3's JSON of one (its shape, dtype, bounds' text)."""
    from gymnasium import spaces

    try:
        shape = tuple(int(n) for n in entry["_shape"])
        dtype = np.dtype(entry["dtype"])
        bounds = []
        for key in ("low", "high"):
            text = str(entry[key])
            if "..." in text:
                raise ValueError("its bounds are summarised")
            values = np.array([float(v) for v in text.replace("[", " ").replace("]", " ").split()])
            bounds.append(values if values.size == int(np.prod(shape)) else np.full(shape, values[0]))
        return spaces.Box(bounds[0].reshape(shape).astype(dtype), bounds[1].reshape(shape).astype(dtype),
                          dtype=dtype)
    except (KeyError, TypeError, ValueError, IndexError) as error:
        raise PolicyError(f"{path}: its {what} cannot be read from the zip's JSON ({error}); {TRUST_HINT}") from None


def build_policy(path: Path, algo: str, config: dict, state_columns: int = 0):
    """The SB3 policy of a model, built as SB3 builds it from the run's own configuration and the spaces the
    zip states, with the weights of its ``policy.pth`` (``torch.load(weights_only=True)``): no pickle is read.
    An asymmetric critic's actor reads all but the last ``state_columns`` of the observation."""
    import torch

    from segway_gym.errors import ConfigError
    from segway_gym.rl.hyperparams import algorithm_kwargs, complete, resolve_policy

    data = zip_json(path)
    observation_space = box_of(data.get("observation_space"), "observation space", path)
    action_space = box_of(data.get("action_space"), "action space", path)
    try:
        hp = complete(dict(config.get("hyperparams") or {}), algo)
        policy_class = resolve_policy(hp["policy"], algo, hp.get("normalize", False))
        kwargs = dict(algorithm_kwargs(hp, algo).get("policy_kwargs") or {})
    except ConfigError as error:
        raise PolicyError(f"{path}: its run's config cannot rebuild the policy ({error}); {TRUST_HINT}") from None
    if isinstance(policy_class, str):
        policy_class = algorithm_class(algo).policy_aliases[policy_class]
    if algo in ("ppo", "a2c", "sac", "ppo_lstm"):  # what SB3's _setup_model passes (off-policy: policy_kwargs)
        kwargs["use_sde"] = bool(data.get("use_sde", False))
    if state_columns:
        kwargs["actor_observation_size"] = int(observation_space.shape[0]) - state_columns
    try:
        policy = policy_class(observation_space, action_space, lambda _: 0.0, **kwargs)
        with zipfile.ZipFile(path) as archive:
            state = torch.load(io.BytesIO(archive.read("policy.pth")), map_location="cpu", weights_only=True)
        policy.load_state_dict(state)
    except Exception as error:  # torch and SB3 raise many kinds for weights that do not fit
        reason = str(error).strip().splitlines()[0] if str(error).strip() else type(error).__name__
        raise PolicyError(f"{path}: its weights do not fit the policy its run's config describes ({reason}); "
                          f"{TRUST_HINT}") from None
    policy.set_training_mode(False)
    return policy
