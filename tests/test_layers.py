"""The package's layers: every import (at the top of a module or inside a function) runs down, and none in a circle.

The layers, lowest first (the docs' architecture page shows the same table):
the errors and the version; the simulation (numpy); the tasks and envs
(gymnasium); control and evaluation, and the pickle-free policies, side by
side; RL (torch, SB3, Optuna); policies by name; the command line.
"""

from __future__ import annotations

import ast
from pathlib import Path

PACKAGE = Path(__file__).resolve().parent.parent / "segway_gym"

LAYERS = {
    "segway_gym.errors": 0, "segway_gym.version": 0,
    "segway_gym.sim": 1,
    "segway_gym.envs": 2,
    "segway_gym.control": 3, "segway_gym.export": 3, "segway_gym.pretrained": 3,
    "segway_gym.rl": 4,
    "segway_gym.policies": 5,
    "segway_gym.cli": 6, "segway_gym.__main__": 6,
}
"""Each part's layer; a module may import its own layer's modules and lower ones. Within layer 3, control and
the exported policies (export, pretrained) do not import each other."""
SIDE_BY_SIDE = ({"control"}, {"export", "pretrained"})


def modules() -> dict[str, Path]:
    found = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The package's modules that ``name`` imports anywhere in its source (functions included)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package.rsplit(".", node.level - 1)[0] if node.level > 1 else package
            module = (f"{base}.{node.module}" if node.module else base) if node.level else node.module
            for alias in node.names:
                found.add(f"{module}.{alias.name}" if f"{module}.{alias.name}" in known else module)
    return {module for module in found if module in known and module != name}


def layer(module: str) -> int:
    matches = [key for key in LAYERS if module == key or module.startswith(key + ".")]
    assert matches, f"{module} belongs to no layer: add it to LAYERS (and to the docs' architecture table)"
    return LAYERS[max(matches, key=len)]


def graph() -> dict[str, set[str]]:
    found = modules()
    return {name: imports(name, path, set(found)) for name, path in found.items()}


def test_every_import_runs_down_the_layers():
    wrong = []
    for module, targets in sorted(graph().items()):
        if module == "segway_gym":  # the package's front: it re-exports the public names of every layer
            continue
        for target in sorted(targets):
            if target == "segway_gym":
                wrong.append(f"{module} imports the package itself (import the module it needs)")
                continue
            mine, theirs = layer(module), layer(target)
            parts = {module.split(".")[1], target.split(".")[1]}
            apart = mine == theirs == 3 and not any(parts <= group for group in SIDE_BY_SIDE)
            if theirs > mine or apart:
                wrong.append(f"{module} (layer {mine}) imports {target} (layer {theirs})")
    assert not wrong, "\n".join(wrong)


FAMILIES = ("planar", "two_wheel")
"""The model families: each has a folder in envs/ and in control/ (and the two-wheeled one its physics in sim/)."""
SHARED = ("segway_gym.envs.core", "segway_gym.control.common", "segway_gym.control.planning")
"""What every family builds on: it imports no family's module."""
REGISTRIES = ("segway_gym.envs.registration", "segway_gym.control.families")
"""The records that name each family's parts: the only modules of envs/ and control/ that import several."""


def family(module: str) -> str | None:
    """The family ``module`` belongs to (None: shared, or above the families)."""
    parts = module.split(".")
    if len(parts) > 2 and parts[1] in ("envs", "control") and parts[2] in FAMILIES:
        return parts[2]
    return "two_wheel" if module == "segway_gym.sim.two_wheel" else None


def test_no_family_imports_another():
    # The two-wheeled physics builds on the planar physics (sim.physics, shared); nothing else crosses.
    wrong = []
    for module, targets in sorted(graph().items()):
        mine = family(module)
        shared = module.startswith(SHARED) or (module.startswith("segway_gym.sim.") and mine is None)
        for target in sorted(targets):
            theirs = family(target)
            if theirs is not None and (shared and theirs is not None or mine is not None and theirs != mine):
                wrong.append(f"{module} ({mine or 'shared'}) imports {target} ({theirs})")
    assert not wrong, "\n".join(wrong)
    assert family("segway_gym.envs.two_wheel.vector") == "two_wheel" and family("segway_gym.envs.core.contract") is None
    assert set(REGISTRIES) <= set(graph())


def test_no_module_imports_itself_through_others():
    edges = graph()
    index, low, stack, on_stack, circles = {}, {}, [], set(), []

    def visit(node):  # Tarjan's strongly connected components
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in edges[node]:
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for node in edges:
        if node not in index:
            visit(node)
    assert not circles, f"import circles (lazy imports count): {circles}"


def test_the_checker_sees_lazy_imports_and_circles(tmp_path):
    # A function-level import counts as much as a top-level one.
    source = tmp_path / "segway_gym" / "sim" / "x.py"
    source.parent.mkdir(parents=True)
    source.write_text("def f():\n    from segway_gym.rl import models\n")
    assert imports("segway_gym.sim.x", source, {"segway_gym.rl.models"}) == {"segway_gym.rl.models"}
    assert layer("segway_gym.rl.models") > layer("segway_gym.sim.x")
