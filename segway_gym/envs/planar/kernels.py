"""Optional compiled batch kernels: the step sequence of :mod:`segway_gym.envs.planar.step`, compiled by numba.

Nothing here restates a formula or a step. The kernel calls the very functions
of :mod:`segway_gym.envs.planar.step` (the actuator and the mechanics, what a step
earns) and, through them and directly, those of :mod:`segway_gym.sim.physics`,
:mod:`segway_gym.sim.disturbances` and :mod:`segway_gym.envs.planar.reward`, compiled
as they are. The physics is handed the branch-free sine and cosine of
:mod:`segway_gym.sim.trig` (within 2 ulp of ``math``'s), with which LLVM
vectorises the physics loop: four envs per instruction, about twice as fast
as with the C library's scalar ``sincos``. :func:`step` applies them env by
env, in parallel over the cores, in one compiled call per step of the batch: a
loop over the actuator, the push and the four RK4 stages, then one over the
sensor, the reward and the termination. One call pays numba's dispatch once and
leaves Python little of the step's bookkeeping. The numpy
path of :class:`~segway_gym.envs.SegwayVectorEnv` stays the reference, and the
tests check that both give the same numbers.

Random numbers: :func:`standard_normals` draws from the env's own
``numpy.random.Generator`` (numba reads its bit generator), and numba's
Gaussian sampler gives exactly numpy's ``standard_normal`` stream, so both
backends see the same noise, at a third of numpy's cost per draw.

Needs ``pip install "segway-gym[fast]"``. Costs: importing numba (about 0.5 s)
and compiling each variant of the kernel on first use (about 10 s: the inlined
RK4 step is large), then loaded from numba's on-disk cache (``cache=True``,
0.5 s). numba's cache key is the kernel's own bytecode and closure, not the
modules it compiles in; the kernels therefore close over a digest of those
modules' sources, so that editing the physics recompiles them.
"""

from __future__ import annotations

import math

import numba
import numpy as np
from numba.extending import register_jitable

from segway_gym.envs.core import compiling
from segway_gym.envs.core.compiling import inlined
from segway_gym.envs.planar import reward as reward_module
from segway_gym.envs.planar import step as step_module
from segway_gym.envs.planar import task
from segway_gym.envs.planar.step import ENERGY, REWARD
from segway_gym.sim import disturbances, physics
from segway_gym.sim.params import ParamsTuple

for _function in (reward_module.cost_terms, reward_module.total_cost, task.is_terminal):
    register_jitable(_function)

compiled_reward = {**inlined(reward_module, ("cost_terms", "total_cost")),
                   "reward_from_cost": compiling.reward_from_cost}
# The step sequence's actuator, calling the inlined physics: the whole nominal step is then one loop body.
_step = inlined(step_module, ("held", "lagged", "actuate", "outcome"),
                {"integrate": compiling.physics["integrate"], "integrate_lagged": compiling.physics["integrate_lagged"],
                 "motor_command": compiling.motor_command,
                 "mechanical_energy": compiling.physics["mechanical_energy"], **compiled_reward})
sin, cos = compiling.sin, compiling.cos
integrate, mechanical_energy = compiling.physics["integrate"], compiling.physics["mechanical_energy"]
actuate, held, lagged = _step["actuate"], _step["held"], _step["lagged"]
outcome = _step["outcome"]
in_bounds = compiling.in_bounds

OBSERVATION_BOUND = compiling.OBSERVATION_BOUND

SOURCES_DIGEST = compiling.sources_digest(reward_module, task, step_module)
"""A digest of the modules the kernels compile in; part of their cache key (see above)."""


@register_jitable
def machine_at(machines, i):
    """Env i's ``(physics.Model, max_torque)`` from the (8, N) machines (rows in SegwayParams' field order)."""
    params = ParamsTuple(machines[0, i], machines[1, i], machines[2, i], machines[3, i],
                         machines[4, i], machines[5, i], machines[6, i], machines[7, i])
    return physics.model(params), params.max_torque


def _kernels(digest: str):
    """The compiled kernels, closed over ``digest`` (:data:`SOURCES_DIGEST`)."""

    @numba.njit(cache=True)
    def standard_normals(rng, out, columns, where=None):
        """Draw standard normals from ``rng`` into ``out`` (N, C): row by row (only the rows ``where`` is
        True, if given), the given ``columns`` of each, in order; the rest of ``out`` keeps its values.
        One thread: a generator has one stream."""
        digest  # noqa: B018  (a closure cell: part of the cache key)
        if where is None:  # two loops: one test of the mask per row made this three times slower
            for i in range(out.shape[0]):
                for k in columns:
                    out[i, k] = rng.standard_normal()
        else:
            for i in np.flatnonzero(where):
                for k in columns:
                    out[i, k] = rng.standard_normal()

    # No loop fusion: numba would merge the physics and the sensor loops into one, and that one is scalar.
    # "contract" lets LLVM fuse a*b + c into one FMA instruction (5 % off the physics; the results move by
    # an ulp, well inside the 1e-12 by which the tests hold the backends together).
    @numba.njit(cache=True, parallel={"fusion": False}, fastmath={"contract"})
    def step(state, action, segway, max_torque, advance, dt, substeps, torque, machines, history, action_delay, noise,
             torque_noise, pushes, steps, force, time_constant, restart, starts,
             weights, tilt_limit, track_limit, obs, terms, energy, reward, terminated,
             tilt_bias, obs_noise_draws, obs_noise, position_resolution, position_reference, velocity_reference,
             shown_reference, command_torque, max_episode_steps, truncated, ended):
        """One step of every env, in place: the physics, the restarts, then what each env returns.

        Returns the number of envs whose energy is not finite (a diverged state).

        The models that are off are passed as None, and numba compiles them out of
        the loops (what a reset and a step of one task pass differs in values only, so that both run one
        compiled variant): the nominal physics loop reads the state and the action and
        writes nothing but the state, a loop shape that LLVM vectorises (four envs
        per instruction, about twice as fast). Writing any other array in it (the
        torque, the step count, a mask of envs to skip) makes it scalar, and so does
        any model that is on. Its body is :func:`segway_gym.envs.planar.step.actuate` of one
        env's values, inlined (``inlined``): a call into a function of (env, arrays)
        measured twice as slow.

        Physics (skipped when ``advance`` is False: a reset's observation):

        * ``segway``, ``max_torque``: the machine of every env (a ``physics.Model`` and N·m), unless
          ``machines`` (8, N) gives each env its own.
        * ``action`` (N,): the clipped actions. ``torque`` (N,): receives the applied torque (and holds the
          motor lag's state); None: the caller sets it (the command × ``max_torque`` on the nominal machine).
        * ``history`` (L, N): the last actions, shifted by one with ``action`` in row 0; the command is
          row ``action_delay`` (else ``action``).
        * ``noise`` (N,): standard normal draws, times ``torque_noise`` (N·m) on the command, which is
          then saturated at ±max_torque (without noise, the clipped action cannot pass it).
        * ``pushes``: the (start, end, force) arrays of each env's push, ``steps`` (N,) the step counts
          (before this step); ``force`` (N,) receives each env's push of this step.
        * ``time_constant`` (s): the motor lag.

        Restarts: the envs of ``restart`` (an index array, empty for none) are put at ``starts`` (4, len(restart)),
        their torque, action history and push at zero. They went through the physics loop too and are
        overwritten: skipping them would put a test in that loop.

        The episode bookkeeping of a step (with physics) is done in the second loop, which is scalar
        anyway: ``steps`` (N,) counts on (a restarted env's from 0), ``command_torque`` (N,), unless None,
        receives the command × ``max_torque`` (the applied torque, where ``torque`` is None), and
        ``truncated`` (N,) and ``ended`` (N, terminated or truncated) are written; a restarted env
        returns reward 0, not terminated, not truncated (the NEXT_STEP autoreset).

        Then, env by env (:func:`segway_gym.envs.planar.step.outcome`): ``terms`` (len(COST_TERMS) + 1, N: the five
        cost terms and their sum), ``energy`` (N,) T + U,
        ``reward`` (N,) and ``terminated`` (N,) from the true (4, N) ``state``; and ``obs`` (N, 4 + L)
        float32: the sensor's reading of the state, the command ``shown_reference`` (N,) if there is one,
        then the first L rows of ``history`` (the last actions). Sensor models that are off are None:
        ``tilt_bias`` (N,), ``obs_noise_draws`` (N, 4) of standard normals (times the standard deviations
        ``obs_noise``). The cost measures the position and the velocity from ``position_reference`` and
        ``velocity_reference`` (N,), where they are not None (else from 0).
        """
        digest  # noqa: B018
        if advance:
            for i in numba.prange(state.shape[1]):
                if history is not None:
                    for j in range(history.shape[0] - 1, 0, -1):
                        history[j, i] = history[j - 1, i]
                    history[0, i] = action[i]
                    commanded = history[action_delay, i]
                else:
                    commanded = action[i]
                if machines is not None:
                    segway_i, max_torque_i = machine_at(machines, i)
                else:
                    segway_i, max_torque_i = segway, max_torque
                if noise is not None:
                    noise_i = noise[i]
                else:
                    noise_i = 0.0
                if pushes is not None:
                    push = disturbances.push_at(steps[i], pushes[0][i], pushes[1][i], pushes[2][i])
                    force[i] = push
                else:
                    push = 0.0
                s = (state[0, i], state[1, i], state[2, i], state[3, i])
                if time_constant is not None:
                    moved = actuate(s, torque[i], commanded, max_torque_i, noise_i, torque_noise, push,
                                    time_constant, dt, substeps, segway_i, lagged, sin, cos, min, max)
                else:
                    moved = actuate(s, 0.0, commanded, max_torque_i, noise_i, torque_noise, push, 0.0, dt,
                                    substeps, segway_i, held, sin, cos, min, max)
                if torque is not None:
                    torque[i] = moved[4]
                state[0, i] = moved[0]
                state[1, i] = moved[1]
                state[2, i] = moved[2]
                state[3, i] = moved[3]
        for j in range(restart.shape[0]):  # none when it is empty
            i = restart[j]
            for k in range(4):
                state[k, i] = starts[k, j]
            if torque is not None:
                torque[i] = 0.0
            if history is not None:
                for k in range(history.shape[0]):
                    history[k, i] = 0.0
            if force is not None:
                force[i] = 0.0
            if advance:
                steps[i] = -1  # counted on to 0 below, where it marks the restart
        first_action = 4 if shown_reference is None else 5
        diverged = 0
        for i in numba.prange(state.shape[1]):
            s = (state[0, i], state[1, i], state[2, i], state[3, i])
            segway_i = machine_at(machines, i)[0] if machines is not None else segway
            x_ref = position_reference[i] if position_reference is not None else 0.0
            v_ref = velocity_reference[i] if velocity_reference is not None else 0.0
            earned = outcome(s, action[i], weights, x_ref, v_ref, segway_i, cos, min)
            for k in range(REWARD):  # the terms and their sum
                terms[k, i] = earned[k]
            reward[i] = earned[REWARD]
            energy[i] = earned[ENERGY]
            done = task.is_terminal(s[0], s[1], tilt_limit, track_limit)
            if not math.isfinite(energy[i]):  # finite exactly when the state is
                diverged += 1
            terminated[i] = done
            if advance:
                steps[i] += 1
                if command_torque is not None:
                    command_torque[i] = (history[action_delay, i] if history is not None else action[i]) * max_torque
                if steps[i] == 0:
                    reward[i] = 0.0
                    terminated[i] = False
                truncated[i] = steps[i] >= max_episode_steps
                ended[i] = terminated[i] | truncated[i]
            reading = s
            if obs_noise_draws is not None or tilt_bias is not None or position_resolution > 0.0:
                draws = (0.0, 0.0, 0.0, 0.0)
                if obs_noise_draws is not None:
                    draws = (obs_noise_draws[i, 0], obs_noise_draws[i, 1], obs_noise_draws[i, 2],
                             obs_noise_draws[i, 3])
                bias = tilt_bias[i] if tilt_bias is not None else 0.0
                reading = disturbances.sense(s, bias, draws, obs_noise, position_resolution)
            for k in range(4):
                obs[i, k] = in_bounds(reading[k], OBSERVATION_BOUND) if done else reading[k]
            if shown_reference is not None:
                obs[i, 4] = shown_reference[i]
            if history is not None:
                for j in range(obs.shape[1] - first_action):
                    obs[i, first_action + j] = history[j, i]
        return diverged

    return standard_normals, step


standard_normals, step = _kernels(SOURCES_DIGEST)
