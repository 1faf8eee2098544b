"""Trained agents that ship with the package, as pickle-free policies (numpy only; no torch, no SB3).

Each is an exported ``.npz`` (:class:`segway_gym.export.ExportedPolicy`), listed
in ``manifest.json`` with how it was trained (the config, seed, steps and commit)
and the figures measured for it. ``evaluate.py pretrained:ppo`` scores one.

>>> import gymnasium as gym, segway_gym
>>> policy = segway_gym.pretrained.load("Segway-v0", "ppo")
>>> env = gym.make("Segway-v0")
>>> obs, _ = env.reset(seed=0)
>>> for _ in range(1000):
...     obs, reward, terminated, truncated, _ = env.step(policy(obs))
...     if terminated or truncated:
...         break
>>> terminated, truncated
(False, True)
"""

from __future__ import annotations

import json
from pathlib import Path

from segway_gym.envs.registration import DEFAULT_ENV_ID
from segway_gym.export.history import with_memory
from segway_gym.export.policy import ExportedPolicy, ExportError

HERE = Path(__file__).resolve().parent
MANIFEST = HERE / "manifest.json"
PREFIX = "pretrained:"
"""How evaluate.py names a shipped agent: ``pretrained:ALGO`` (the env of --env, else Segway-v0) or
``pretrained:ENV_ID/ALGO``."""


def manifest() -> dict:
    """{env_id: {algo: entry}}: each entry's ``file``, ``training`` (config, seed, steps, commit) and
    ``figures`` (the measured evaluation and the check the tests hold it to)."""
    with open(MANIFEST) as handle:
        return json.load(handle)


def available() -> list[tuple[str, str]]:
    """(env_id, algo) of every shipped agent."""
    return [(env_id, algo) for env_id, agents in manifest().items() for algo in agents]


def entry(env_id: str, algo: str) -> dict:
    """The manifest entry of one agent; ExportError naming what ships when there is none."""
    agents = manifest()
    if algo not in agents.get(env_id, {}):
        names = ", ".join(f"{e}/{a}" for e, a in available())
        raise ExportError(f"no pretrained {algo!r} agent for {env_id!r}; shipped: {names}")
    return agents[env_id][algo]


def path(env_id: str, algo: str) -> Path:
    return HERE / entry(env_id, algo)["file"]


def load(env_id: str = DEFAULT_ENV_ID, algo: str = "ppo"):
    """A shipped agent, ready to act: ``policy(obs)`` gives the action for ``env.step``."""
    return with_memory(ExportedPolicy.load(path(env_id, algo)))


def parse(spec: str, default_env: str | None = None) -> tuple[str, str]:
    """(env_id, algo) of ``pretrained:ALGO`` or ``pretrained:ENV_ID/ALGO``."""
    name = spec[len(PREFIX):] if spec.startswith(PREFIX) else spec
    env_id, _, algo = name.rpartition("/")
    return env_id or default_env or DEFAULT_ENV_ID, algo
