"""What every family's compiled kernels share: numba's inlining of plain functions, and the simulation's
functions compiled once for all of them.

The physics of every family, the actuator, the sensor and the reward are plain
arithmetic written once for floats and arrays (:mod:`segway_gym.sim`); numba
compiles those very functions. :func:`inlined` compiles a module's functions so
that they call each other inlined (the physics loop vectorises only as one
piece of code); this module holds what every family's kernels call: the
branch-free sine and cosine of :mod:`segway_gym.sim.trig`, the planar physics
(which the two-wheeled physics builds on), the motor's response and the
reward's bound. Imported only by a family's kernels, on use: it imports numba.
"""

from __future__ import annotations

import hashlib
import inspect
import types

import numba
from numba.extending import register_jitable

from segway_gym.envs.core import contract
from segway_gym.envs.core import reward as reward_module
from segway_gym.sim import disturbances, trig
from segway_gym.sim import physics as planar_physics

for _function in (planar_physics.model, planar_physics.mass_matrix, planar_physics.equations_of_motion,
                  planar_physics.solve_mass_matrix, planar_physics.accelerations, planar_physics.state_derivative,
                  planar_physics.rk4_step, planar_physics.rk4_stages, planar_physics.integrate,
                  planar_physics.lag_profile, planar_physics.integrate_lagged, planar_physics.kinetic_energy,
                  planar_physics.potential_energy, planar_physics.mechanical_energy, disturbances.sense,
                  disturbances.motor_command, disturbances.push_at, reward_module.reward_from_cost,
                  contract.in_bounds):
    register_jitable(_function)


def inlined(module, names, calls=None, inline="always"):
    """``module``'s functions ``names``, compiled with ``numba.njit(inline="always")``: their own code
    objects, under a copy of the module's globals in which these names (and ``calls``, {name: dispatcher}
    of functions they call from other modules) are the compiled versions, so that they call each other
    inlined. {name: dispatcher}.

    Why: the physics loop vectorises only if the whole RK4 step is one piece of code by the time LLVM
    sees it; left as calls (LLVM does not inline a function that large), the loop stays scalar, about
    twice as slow. numba inlines ``njit(inline="always")`` calls in its untyped IR, in about a second;
    ``register_jitable(inline="always")`` inlines in the typed IR and re-types the kernel at every call
    site: minutes per kernel, and an internal error with the robust models. ``inline="never"`` compiles them
    as functions of their own instead, whose array code the parallel kernel that calls them does not analyse.
    """
    namespace = dict(vars(module))
    namespace.update(calls or {})
    for name in names:
        function = getattr(module, name)
        copy = types.FunctionType(function.__code__, namespace, name, function.__defaults__, function.__closure__)
        namespace[name] = numba.njit(inline=inline, fastmath={"contract"})(copy)
    return {name: namespace[name] for name in names}


def stand_in(module, functions: dict) -> types.ModuleType:
    """A stand-in for ``module`` whose functions are the compiled ``functions``: code that calls another module's
    functions as ``module.name`` (the two-wheeled physics calls the planar physics so) reaches the compiled ones,
    for numba resolves such an attribute on whatever module the global is."""
    module_stand_in = types.ModuleType(module.__name__)
    vars(module_stand_in).update(functions)
    return module_stand_in


def sources_digest(*modules) -> str:
    """A digest of the sources of ``modules`` and of the ones compiled here: part of a kernel's cache key.

    numba's cache key is the kernel's own bytecode and closure, not the modules it compiles in; the kernels
    therefore close over this digest, so that editing the physics recompiles them."""
    shared = (planar_physics, disturbances, reward_module, contract, trig)
    return hashlib.sha256(b"".join(inspect.getsource(module).encode() for module in shared + modules)).hexdigest()


_trig = inlined(trig, ("reduce", "_pick", "sin", "cos"))
sin, cos = _trig["sin"], _trig["cos"]
physics = inlined(planar_physics, ("mass_matrix", "equations_of_motion", "solve_mass_matrix", "accelerations",
                                   "state_derivative", "rk4_stages", "integrate", "lag_profile", "integrate_lagged",
                                   "kinetic_energy", "potential_energy", "mechanical_energy"))
"""The planar physics (:mod:`segway_gym.sim.physics`), compiled inlined: {name: dispatcher}."""
motor_command = inlined(disturbances, ("motor_command",))["motor_command"]
reward_from_cost = inlined(reward_module, ("reward_from_cost",))["reward_from_cost"]
in_bounds = contract.in_bounds
OBSERVATION_BOUND = contract.OBSERVATION_BOUND
