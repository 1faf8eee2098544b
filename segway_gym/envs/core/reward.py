"""What every family's reward shares: a survival bonus minus the step's cost, capped (the planar reward's
form, ``docs/physics.md``; each family's cost terms are its own)."""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

from segway_gym.sim.validation import non_negative, positive


class Weights:
    """What every family's reward weights do alike (each family's are a frozen dataclass of floats over this):
    every weight is checked non-negative and ``max_cost`` positive as it is built, a bad one refused by name; they
    read as a dict, and as the plain named tuple that numba compiles attribute access on (:func:`tuple_of`)."""

    __slots__ = ()
    Tuple: type

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            check = positive if field.name == "max_cost" else non_negative
            object.__setattr__(self, field.name, check(field.name, getattr(self, field.name)))

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)

    def as_tuple(self):
        """The weights as a plain named tuple (what numba compiles attribute access on)."""
        return self.Tuple(*dataclasses.astuple(self))


def tuple_of(weights_class: type, name: str) -> type:
    """The named tuple of a :class:`Weights` dataclass's fields, which becomes its ``Tuple``: defined in the
    dataclass's module, so that it pickles by name."""
    tuple_type = NamedTuple(name, [(field.name, float) for field in dataclasses.fields(weights_class)])
    tuple_type.__module__ = weights_class.__module__
    weights_class.Tuple = tuple_type
    return tuple_type


def reward_from_cost(cost, weights, minimum=min):
    """alive_bonus - min(cost, max_cost); a NaN cost (a diverged state) counts as max_cost.

    ``minimum`` is ``min`` for floats (``min(max_cost, nan)`` is max_cost) and
    ``numpy.fmin`` for arrays (which ignores NaN).
    """
    return weights.alive_bonus - minimum(weights.max_cost, cost)
