"""Optional compiled batch kernels: the functions of physics.py and reward.py, compiled by numba.

Nothing here restates a formula. numba's ``register_jitable`` lets compiled code
call the plain Python functions of :mod:`segway_gym.sim.physics` and
:mod:`segway_gym.envs.reward` as they are, with their default ``math.sin`` and
``math.cos``; the loops below apply them env by env, in parallel over the
cores, which fuses the four RK4 stages into one pass over memory. The numpy
path of :class:`~segway_gym.envs.SegwayVectorEnv` stays the reference, and the
tests check that both give the same numbers.

Needs ``pip install "segway-gym[fast]"``. Costs: importing numba (about 0.5 s)
and compiling on first use (a few seconds, then loaded from numba's on-disk
cache, ``cache=True``).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numba
from numba.extending import register_jitable

from segway_gym.envs import reward as reward_module
from segway_gym.envs import task
from segway_gym.sim import physics

for _function in (physics.mass_matrix, physics.forcing, physics.accelerations, physics.state_derivative,
                  physics.rk4_step, physics.integrate, physics.kinetic_energy, physics.potential_energy,
                  physics.mechanical_energy, reward_module.cost_terms, reward_module.reward_from_cost,
                  task.is_terminal):
    register_jitable(_function)


class ParamsTuple(NamedTuple):
    wheel_mass: float
    wheel_radius: float
    wheel_inertia: float
    body_mass: float
    body_length: float
    body_inertia: float
    gravity: float
    max_torque: float


class WeightsTuple(NamedTuple):
    alive_bonus: float
    tilt_weight: float
    tilt_rate_weight: float
    position_weight: float
    velocity_weight: float
    torque_weight: float
    max_cost: float


def as_tuple(frozen, tuple_type):
    """A SegwayParams or RewardWeights as the namedtuple numba compiles attribute access on."""
    return tuple_type(**dataclasses.asdict(frozen))


@numba.njit(cache=True, parallel=True)
def integrate(state, torque, dt, substeps, params):
    """Advance the (4, N) float64 ``state`` in place by ``dt`` under per-env ``torque`` (N·m)."""
    for i in numba.prange(state.shape[1]):
        x, phi, x_dot, phi_dot = physics.integrate(
            (state[0, i], state[1, i], state[2, i], state[3, i]), torque[i], dt, substeps, params)
        state[0, i] = x
        state[1, i] = phi
        state[2, i] = x_dot
        state[3, i] = phi_dot


@numba.njit(cache=True, parallel=True)
def observe(state, action, params, weights, tilt_limit, track_limit, obs, terms, energy, reward, terminated):
    """Fill, env by env: ``obs`` (N, 4) float32, ``terms`` (6, N: the five cost terms and their sum),
    ``energy`` (N,) T + U, ``reward`` (N,) and ``terminated`` (N,), from the (4, N) ``state``."""
    for i in numba.prange(state.shape[1]):
        s = (state[0, i], state[1, i], state[2, i], state[3, i])
        costs = reward_module.cost_terms(s, action[i], weights)
        cost = costs[0] + costs[1] + costs[2] + costs[3] + costs[4]
        for k in range(5):
            terms[k, i] = costs[k]
        terms[5, i] = cost
        reward[i] = reward_module.reward_from_cost(cost, weights)
        energy[i] = physics.mechanical_energy(s, params)
        terminated[i] = task.is_terminal(s[0], s[1], tilt_limit, track_limit)
        for k in range(4):
            obs[i, k] = s[k]
