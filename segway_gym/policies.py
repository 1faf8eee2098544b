"""Policies by the names a command line gives them: baselines, exported files, shipped agents and SB3 models.

A POLICY argument of ``segway-gym evaluate`` (and of the benchmark scripts) is

* a classical baseline of :mod:`segway_gym.control.planar.baselines` (``lqr``,
  ``lqr_delay``, ``lqg``, ``mpc``, ``pid``, ``zero``, ``random``), designed for the task;
* an exported policy file, ``.npz`` or ``.onnx`` (:mod:`segway_gym.export`);
* a shipped agent, ``pretrained:ALGO`` or ``pretrained:ENV_ID/ALGO``
  (:mod:`segway_gym.pretrained`);
* the path of an SB3 model ``.zip`` written by train.py or RL Zoo
  (:mod:`segway_gym.rl.models`; needs the ``train`` extra).

This module sits above every layer it draws on: it imports the RL layer only
for a ``.zip``, so that evaluating baselines and exported policies needs no
torch. Policies of one table are scored on one task: the one they were trained
on, unless the caller names another.

>>> resolved = resolve(["lqr", "pretrained:ppo"])
>>> resolved.env_id, sorted(resolved.policies), sorted(resolved.model_names)
('Segway-v0', ['lqr', 'pretrained-ppo'], ['pretrained-ppo'])
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

from segway_gym.control.planar import baselines
from segway_gym.envs import registration
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.errors import PolicyError
from segway_gym.export import LOADABLE, ExportedPolicy, load_policy, with_memory
from segway_gym.pretrained import PREFIX
from segway_gym.pretrained import load as load_pretrained
from segway_gym.pretrained import parse as parse_pretrained

MODEL_SUFFIX = ".zip"
"""An SB3 model's file."""


class Resolved(NamedTuple):
    """What :func:`resolve` gives: the task the policies are scored on, and the policies by their table names."""

    env_id: str
    env_kwargs: dict
    policies: dict
    """{name: policy} in the order given; a baseline is already designed for ``env_kwargs``."""
    model_names: set
    """The names of the learned policies (files, shipped agents, models): the ones scored against LQR."""


def is_policy_file(spec: str) -> bool:
    """Whether a POLICY argument names a model or policy file (or a shipped agent) rather than a baseline."""
    return spec.startswith(PREFIX) or Path(spec).suffix in (MODEL_SUFFIX, *LOADABLE) or os.sep in spec


def policy_name(spec: str, taken: set[str], clashing: set[str] = frozenset()) -> str:
    """The table name of a POLICY argument: a baseline's name, a file's stem (its whole name where the stem is one
    of ``clashing``: ``ppo.onnx`` beside ``ppo.npz``), ``pretrained-ENV-ALGO``; a name already ``taken`` gets
    ``_2``, ``_3``..."""
    if spec.startswith(PREFIX):
        name = spec.replace(":", "-").replace("/", "-")
    elif Path(spec).suffix in (MODEL_SUFFIX, *LOADABLE):
        name = Path(spec).name if Path(spec).stem in clashing else Path(spec).stem
    else:
        name = spec
    base, n = name, 2
    while name in taken:
        name, n = f"{base}_{n}", n + 1
    return name


def load_exported(spec: str, env_id: str | None = None):
    """(policy, its env id, its env kwargs) of an exported .npz/.onnx file or a shipped agent."""
    policy = load_pretrained(*parse_pretrained(spec, env_id)) if spec.startswith(PREFIX) else load_policy(spec)
    meta = getattr(policy, "metadata", {}) or {}
    if meta.get("observation_filter") and isinstance(getattr(policy, "policy", None), ExportedPolicy):
        policy = filtered(policy.policy)
    return policy, meta.get("env_id"), dict(meta.get("env_kwargs") or {})


def filtered(policy: ExportedPolicy):
    """An exported policy behind a Kalman filter as the evaluations run it: its network behind a filter designed
    anew for each task it meets (:class:`~segway_gym.control.planar.estimation.FilteredPolicy`), as for the model it
    came from and as ``lqg``; the filter it carries is the one of the task it was exported for, which its ``.onnx``
    and ``.c`` forms run on a machine."""
    from segway_gym.control.common import designed_for
    from segway_gym.control.planar.estimation import FilteredPolicy

    meta = policy.metadata
    task = registration.env_kwargs(meta.get("env_id") or registration.DEFAULT_ENV_ID, meta.get("env_kwargs") or {})
    described = meta["observation_filter"]
    settings = {key: described[key] for key in ("model_noise", "bias_drift", "residual_scale") if key in described}
    return FilteredPolicy(with_memory(policy.network()), designed_for(task), **settings)


def policy_task(spec: str, algo: str | None = None, env_id: str | None = None):
    """(the loaded policy or None, its env id, its env kwargs) of a policy file: an export or a shipped agent is
    loaded (it carries its task); an SB3 .zip only read for its run's settings (None: it loads on a task)."""
    if spec.startswith(PREFIX) or Path(spec).suffix in LOADABLE:
        return load_exported(spec, env_id)
    from segway_gym.rl import models

    models.check_model_file(spec)
    _, run_env_id, kwargs = models.model_settings(Path(spec), algo)
    return None, run_env_id, kwargs


def resolve(specs: list[str], cli_kwargs: dict | None = None, algo: str | None = None, seed: int = 0,
            env_id: str | None = None, trust_pickle: bool = False) -> Resolved:
    """The policies of the POLICY arguments ``specs``, on one task: ``env_id`` (a registered id) with
    ``cli_kwargs`` on top, else the task the learned policies were trained on, else Segway-v0.

    ``algo`` names the algorithm of ``.zip`` models whose run folder does not; ``seed`` seeds ``random``;
    ``trust_pickle`` loads ``.zip`` models with SB3's pickle (:func:`segway_gym.rl.models.load_model`).
    PolicyError for a name that is no policy, for learned policies of different tasks in one table (unless
    the task is named), and for a policy whose observation does not fit the task.
    """
    cli_kwargs = dict(cli_kwargs or {})
    file_specs = [s for s in specs if is_policy_file(s)]
    for spec in specs:
        if spec not in baselines.BASELINES and spec not in file_specs:
            raise baselines.unknown_policy(spec)
    exported = {}  # exported policies are loaded once: they carry their own task
    tasks = {}
    for spec in file_specs:
        policy, run_env_id, kwargs = policy_task(spec, algo, env_id)
        if policy is not None:
            exported[spec] = policy
        # Policies are scored on the task they were trained on, unless the caller says otherwise; policies of
        # different tasks cannot share one table.
        tasks.setdefault((run_env_id or env_id, repr(sorted(kwargs.items()))), (spec, run_env_id, kwargs))
    saved = {}
    if tasks:
        if len(tasks) > 1 and env_id is None and not cli_kwargs:
            (first, *_), (second, *_) = list(tasks.values())[:2]
            raise PolicyError(f"{first} and {second} were trained on different tasks and cannot share one table; "
                              f"evaluate them apart, or name the task with --env/--env-kwargs")
        _, run_env_id, saved = next(iter(tasks.values()))
        env_id = env_id or run_env_id
    env_id = env_id or registration.DEFAULT_ENV_ID
    env_kwargs = registration.env_kwargs(env_id, {**saved, **cli_kwargs})
    task = SegwayTask.from_kwargs(**env_kwargs)  # validate once, before anything runs
    stems = [Path(spec).stem for spec in file_specs if not spec.startswith(PREFIX)]
    clashing = {stem for stem in stems if stems.count(stem) > 1}
    resolved, model_names = {}, set()
    for spec in specs:
        name = policy_name(spec, set(resolved), clashing)
        if spec in exported:
            size, env_size = exported[spec].observation_size, task.observation_space().shape[0]
            if not 4 <= size <= env_size:
                raise PolicyError(f"{spec}: the policy observes {size} values, the env gives {env_size}")
            resolved[name] = exported[spec]
            model_names.add(name)
        elif spec in file_specs:
            from segway_gym.rl import models

            resolved[name] = models.load_model(spec, env_kwargs, algo, trust_pickle)
            model_names.add(name)
        else:
            resolved[name] = baselines.baseline(spec, env_kwargs, seed)
    return Resolved(env_id, env_kwargs, resolved, model_names)
