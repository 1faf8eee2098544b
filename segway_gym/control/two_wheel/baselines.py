"""The two-wheeled baseline policies by the names evaluate.py's command line gives them.

* ``lqr``: :class:`~segway_gym.control.two_wheel.controllers.TwoWheelLQR`, riding on the commands or on pure
  pursuit's along a path;
* ``mpc``: :class:`~segway_gym.control.two_wheel.mpc.TwoWheelMPC`, the nonlinear MPC (CasADi, the ``optimal``
  extra);
* ``zero``: no torque on either wheel.
"""

from __future__ import annotations

from segway_gym.control.two_wheel.controllers import TwoWheelLQR, TwoWheelZero
from segway_gym.envs.two_wheel.task import TwoWheelTask

TWO_WHEEL_BASELINES = ("lqr", "mpc", "zero")
"""The two-wheeled baselines' names (the module docstring)."""


def two_wheel_baseline(name: str, env_kwargs: dict):
    """The two-wheeled baseline ``name`` (:data:`TWO_WHEEL_BASELINES`) for the task of ``env_kwargs``."""
    task = TwoWheelTask.from_kwargs(**env_kwargs)
    if name == "lqr":
        return TwoWheelLQR(task)
    if name == "mpc":
        from segway_gym.control.two_wheel import mpc  # CasADi is imported only for it

        return mpc.two_wheel_mpc(task)
    if name == "zero":
        return TwoWheelZero()
    raise ValueError(f"unknown two-wheeled baseline {name!r}: use one of {', '.join(TWO_WHEEL_BASELINES)}")
