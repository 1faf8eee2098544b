"""The Sphinx extension of segway-gym's docs: a page per registered env, generated from the code at each build.

As Gymnasium generates its env pages from the envs' docstrings, this writes
``envs/<id>.md`` for every id of ``segway_gym.ALL_ENV_IDS``: a frame rendered by the env itself (LQR riding
it for 1.5 s), what the id adds to its class's defaults,
its spaces and episode length, and the manual, which is the docstring of the
env class the id is registered with (turned from its reStructuredText roles and
doctest lines into MyST). ``envs/index.md`` lists them. The generated files are
not in git (``docs/.gitignore``). In the API reference, an env class's docstring
is that manual, which autodoc would render as reStructuredText; it shows a link
to the env pages instead.
"""

from __future__ import annotations

import importlib
import inspect
import json
import re
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent
ENV_DIR = HERE / "envs"
FRAME_DIR = HERE / "_static" / "envs"
FRAME_STEPS = 150
"""Steps of LQR before the frame is taken (1.5 s at the default dt): the machine moving, the command shown."""

ROLE = re.compile(r":(class|func|mod|meth|data|attr|exc|obj):`([^`]+)`")


def slug(env_id: str) -> str:
    return env_id.lower()


def manual_class(env_id: str):
    """The env class ``env_id`` is registered with (its entry point)."""
    import gymnasium as gym

    module, _, name = gym.spec(env_id).entry_point.partition(":")
    return getattr(importlib.import_module(module), name)


def is_manual(docstring: str | None) -> bool:
    """Whether a docstring is an env's manual (Gymnasium's layout: it opens with ``## Description``)."""
    return bool(docstring) and inspect.cleandoc(docstring).startswith("## Description")


def to_myst(docstring: str) -> str:
    """An env manual as MyST Markdown: roles as MyST roles, doctest lines as ``pycon`` blocks."""
    text = ROLE.sub(r"{py:\1}`\2`", inspect.cleandoc(docstring))
    lines, out, i = text.splitlines(), [], 0
    while i < len(lines):
        if lines[i].lstrip().startswith(">>> "):
            block = []
            while i < len(lines) and lines[i].strip():
                block.append(lines[i])
                i += 1
            out += ["```pycon", *block, "```"]
        else:
            out.append(lines[i])
            i += 1
    return "\n".join(out) + "\n"


def render_frame(env_id: str, path: Path) -> None:
    """A frame of ``env_id`` after LQR has ridden it from seed 0's start for :data:`FRAME_STEPS` steps."""
    import gymnasium as gym
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from segway_gym.control.families import control_of
    from segway_gym.envs.registration import env_kwargs

    env = gym.make(env_id, render_mode="rgb_array")
    policy = control_of(env_id).baseline("lqr", env_kwargs(env_id))
    obs, _ = env.reset(seed=0)
    for _ in range(FRAME_STEPS):
        obs, _, terminated, truncated, _ = env.step(policy(obs))
        if terminated or truncated:
            break
    path.parent.mkdir(parents=True, exist_ok=True)
    plt.imsave(path, env.render())
    env.close()


def space(box) -> str:
    """A Box as ``Box(shape, dtype)`` and each component's bounds, the float32 range shown as ±max."""
    import numpy as np

    top = float(np.finfo(np.float32).max)

    def bound(value: float) -> str:
        return ("max" if value > 0 else "-max") if abs(float(value)) >= top else f"{float(value):g}"

    columns = ", ".join(f"[{bound(low)}, {bound(high)}]" for low, high in zip(box.low, box.high, strict=True))
    return f"`Box({box.shape}, {box.dtype})`, by component {columns}"


def env_page(env_id: str) -> str:
    import gymnasium as gym

    from segway_gym.envs.registration import DEFAULT_ENV_ID, ENV_DEFAULTS, ENV_SUMMARIES, TWO_WHEEL_DEFAULTS

    spec = gym.spec(env_id)
    env = gym.make(env_id)
    dt = env.unwrapped.dt
    cls = manual_class(env_id)
    added = {**ENV_DEFAULTS, **TWO_WHEEL_DEFAULTS}[env_id]
    base = f"`{DEFAULT_ENV_ID}`'s arguments" if env_id in ENV_DEFAULTS else f"`{cls.__qualname__}`'s defaults"
    rows = [
        ("Make", f'`gym.make("{env_id}")`'),
        ("Batched", f'`gym.make_vec("{env_id}", num_envs=N, vectorization_mode="vector_entry_point")`'),
        ("Action space", space(env.action_space)),
        ("Observation space", space(env.observation_space)),
        ("Episode", f"{spec.max_episode_steps} steps of {dt:g} s ({spec.max_episode_steps * dt:g} s), then truncated"),
        ("Env class", f"{{py:class}}`{cls.__module__}.{cls.__qualname__}`"),
    ]
    env.close()
    summary = ENV_SUMMARIES[env_id]
    lines = [f"# {env_id}", "", f"{summary[0].upper()}{summary[1:]}.", "",
             f"![{env_id}, LQR riding it](../_static/envs/{slug(env_id)}.png)", "",
             "| | |", "|---|---|", *(f"| {name} | {value} |" for name, value in rows), ""]
    if added:
        lines += [f"What `{env_id}` adds to {base} (any of them can be changed in `gym.make`):", "",
                  "| argument | value |", "|---|---|", *(f"| `{key}` | `{json.dumps(value)}` |"
                                                      for key, value in added.items()), ""]
    else:
        lines += ["Every argument at its default: the reference task that the other ids change.", ""]
    lines += [f"## The manual: `{cls.__qualname__}`", "",
              f"The env's own docstring (`help(segway_gym.{cls.__qualname__})`), the same for every id of the class; "
              "its sections are Gymnasium's.", ""]
    # The manual's sections one level down, under the page's own.
    lines += [re.sub(r"^(#+) ", r"#\1 ", line) for line in to_myst(cls.__doc__).splitlines()]
    return "\n".join(lines) + "\n"


def generate(app=None) -> None:
    """Write the env pages, their index and frames (Sphinx's ``builder-inited``)."""
    import segway_gym
    from segway_gym.envs.registration import ENV_SUMMARIES

    ENV_DIR.mkdir(exist_ok=True)
    index = ["# The environments", "",
             "Every registered id, a page each. Importing `segway_gym` registers them; "
             '`gym.make("segway_gym:ID")` works without the import.', "",
             "| id | what it is |", "|---|---|"]
    ids = segway_gym.ALL_ENV_IDS
    index += [f"| [{env_id}]({slug(env_id)}.md) | {ENV_SUMMARIES[env_id]} |" for env_id in ids]
    index += ["", "```{toctree}", ":hidden:", "", *(slug(env_id) for env_id in ids), "```", ""]
    _write(ENV_DIR / "index.md", "\n".join(index))
    for env_id in ids:
        _write(ENV_DIR / f"{slug(env_id)}.md", env_page(env_id))
        frame = FRAME_DIR / f"{slug(env_id)}.png"
        render_frame(env_id, frame)


def _write(path: Path, text: str) -> None:
    """Write only what changed, so that Sphinx rebuilds only the pages that did."""
    if not path.is_file() or path.read_text() != text:
        path.write_text(text)


def point_to_env_pages(app, what, name, obj, options, lines) -> None:
    """An env class's manual is on its env pages; autodoc would render its Markdown as reStructuredText."""
    if what == "class" and is_manual(getattr(obj, "__doc__", None)):
        lines[:] = ["A Gymnasium env; its manual (spaces, rewards, arguments, version history) is on the pages of "
                    "the ids it is registered as, :doc:`/envs/index`."]


def setup(app):
    import os

    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    app.connect("builder-inited", generate)
    app.connect("autodoc-process-docstring", point_to_env_pages)
    return {"version": "1", "parallel_read_safe": True}
