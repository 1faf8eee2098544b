"""Physical parameters of the Segway model (the seed's symbols in brackets)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class SegwayParams:
    """Physical parameters of the planar Segway of ``shared/seed/segway_lagrange.md``.

    The defaults describe a full-size Segway PT carrying an adult rider. They are
    rounded, representative figures, not a measured machine: the published Segway
    PT i2 figures (about 48 kg with 19-inch, 0.48 m tyres) plus a 75 kg rider.
    The chassis without its wheels (about 35 kg) and the rider make up the body;
    their joint centre of gravity sits about 0.8 m above the axle. The inertias
    use textbook shapes: a tyre with most of its mass at the rim (0.6 M R^2) and
    a slender uniform rod for the body (m l^2 / 12).

    With these numbers the upright is unstable with a time constant of about
    0.2 s (one real eigenvalue near +5.1 1/s), zero torque falls within a second
    or so, and a 200 N·m motor limit lets LQR catch the default starting states.
    """

    wheel_mass: float = 10.0
    """M, kg: mass of the wheels (both wheels of the real machine, lumped)."""
    wheel_radius: float = 0.24
    """R, m: wheel radius; the wheel angle is psi = x / R."""
    wheel_inertia: float = 0.35
    """I, kg·m²: inertia of the wheels about the axle."""
    body_mass: float = 110.0
    """m, kg: mass of the body (chassis and rider)."""
    body_length: float = 1.6
    """l, m: body length; its centre of gravity C sits l/2 above the axle B."""
    body_inertia: float = 23.5
    """theta (vartheta), kg·m²: body inertia about its centre of gravity C."""
    gravity: float = 9.81
    """g, m/s²: gravitational acceleration."""
    max_torque: float = 200.0
    """N·m: motor torque limit |u| <= max_torque; an action of ±1 applies it."""

    def __post_init__(self) -> None:
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"SegwayParams.{field.name} must be a number, got {value!r}")
            if not math.isfinite(value) or value <= 0:
                raise ValueError(
                    f"SegwayParams.{field.name} must be finite and positive, got {value!r}"
                )
            # Store plain floats so the physics never sees numpy scalars or ints.
            object.__setattr__(self, field.name, float(value))

    def replace(self, **changes: float) -> SegwayParams:
        """A copy with some fields changed (validated like the constructor)."""
        unknown = set(changes) - {f.name for f in dataclasses.fields(self)}
        if unknown:
            raise ValueError(f"unknown SegwayParams field(s): {sorted(unknown)}")
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict[str, float]:
        return dataclasses.asdict(self)
