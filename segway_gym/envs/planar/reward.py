"""The reward: a survival bonus minus a bounded quadratic (LQR-shaped) cost::

    cost = tilt_weight·phi² + tilt_rate_weight·phi_dot² + position_weight·(x - x_ref)²
           + velocity_weight·(x_dot - v_ref)² + torque_weight·a²,       a = u / max_torque ∈ [-1, 1]
    reward = alive_bonus - min(cost, max_cost)

The references x_ref and v_ref are 0 (balance at the origin, at rest) unless a
tracking task commands a position or a speed (:mod:`segway_gym.envs.core.commands`).

Near the upright the reward is exactly ``alive_bonus`` minus the quadratic form
x^T Q x + a^T R a, so the LQR controller of :mod:`segway_gym.control.planar.controllers`,
built from these same weights, optimises what RL agents are paid for. Capping
the cost keeps every step's reward inside [alive_bonus - max_cost, alive_bonus].
With the defaults (max_cost = alive_bonus = 1) the reward lies in [0, 1], so
staying up is never worse than falling.

Like the physics, these functions are plain arithmetic and serve floats and
arrays alike; ``minimum`` is ``min`` for floats and ``numpy.minimum`` for arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

from segway_gym.envs.core.reward import Weights, tuple_of

COST_TERMS = ("cost_tilt", "cost_tilt_rate", "cost_position", "cost_velocity", "cost_torque")


@dataclass(frozen=True, slots=True)
class RewardWeights(Weights):
    """Weights of the reward. All are non-negative; ``max_cost`` must be positive."""

    alive_bonus: float = 1.0
    """Paid every step the Segway is up (the survival bonus)."""
    tilt_weight: float = 10.0
    """Per rad² of tilt phi."""
    tilt_rate_weight: float = 0.1
    """Per (rad/s)² of tilt rate phi_dot."""
    position_weight: float = 0.1
    """Per m² of distance x from the origin."""
    velocity_weight: float = 0.1
    """Per (m/s)² of wheel velocity x_dot."""
    torque_weight: float = 0.1
    """Per unit² of the normalised action a = u / max_torque."""
    max_cost: float = 1.0
    """Cap on the per-step cost, which bounds the reward from below."""



WeightsTuple = tuple_of(RewardWeights, "WeightsTuple")


def cost_terms(state, action, weights, position_reference=0.0, velocity_reference=0.0):
    """The five quadratic cost terms, in the order of :data:`COST_TERMS`.

    ``action`` is the normalised, already clipped action a = u / max_torque; the
    position and velocity terms measure x - x_ref and x_dot - v_ref (m, m/s).
    """
    x, phi, x_dot, phi_dot = state
    position_error = x - position_reference
    velocity_error = x_dot - velocity_reference
    return (
        weights.tilt_weight * phi * phi,
        weights.tilt_rate_weight * phi_dot * phi_dot,
        weights.position_weight * position_error * position_error,
        weights.velocity_weight * velocity_error * velocity_error,
        weights.torque_weight * action * action,
    )


def total_cost(terms):
    """The cost: the sum of the five :func:`cost_terms`."""
    return terms[0] + terms[1] + terms[2] + terms[3] + terms[4]
