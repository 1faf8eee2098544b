"""What every family's reward shares: a survival bonus minus the step's cost, capped (the planar reward's
form, ``docs/physics.md``; each family's cost terms are its own)."""

from __future__ import annotations


def reward_from_cost(cost, weights, minimum=min):
    """alive_bonus - min(cost, max_cost); a NaN cost (a diverged state) counts as max_cost.

    ``minimum`` is ``min`` for floats (``min(max_cost, nan)`` is max_cost) and
    ``numpy.fmin`` for arrays (which ignores NaN).
    """
    return weights.alive_bonus - minimum(weights.max_cost, cost)
