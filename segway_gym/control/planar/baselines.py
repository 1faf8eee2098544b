"""The classical baseline policies by the names evaluate.py's command line gives them.

* ``lqr``: :func:`segway_gym.control.planar.controllers.lqr`, designed for the task's nominal machine;
* ``lqr_delay``: LQR through the task's known motor lag and delay
  (:class:`~segway_gym.control.planar.controllers.DelayCompensatedLQR`);
* ``lqg``: ``lqr_delay`` on the state a steady-state Kalman filter estimates from the task's sensors
  (:class:`~segway_gym.control.planar.estimation.LQG`);
* ``mpc``: nonlinear model predictive control on the exact model, with the motor and tilt limits as
  constraints and LQR's cost-to-go as its terminal cost, behind ``lqg``'s filter where the sensor is noisy
  (:func:`segway_gym.control.planar.mpc.mpc`; needs CasADi, the ``optimal`` extra);
* ``pid``: the PD controller (a PID without integral action);
* ``zero``: no torque; ``random``: uniform random actions.
"""

from __future__ import annotations

from segway_gym.control.planar import controllers, estimation
from segway_gym.control.planar.controllers import Policy
from segway_gym.envs.planar.task import SegwayTask
from segway_gym.errors import PolicyError

BASELINES = ("lqr", "lqr_delay", "lqg", "mpc", "pid", "zero", "random")


def unknown_policy(name: str) -> PolicyError:
    return PolicyError(f"unknown policy {name!r}: use one of {', '.join(BASELINES)} or the path of an SB3 .zip")


def baseline(name: str, env_kwargs: dict, seed: int = 0) -> Policy:
    """The baseline ``name`` designed for the task of ``env_kwargs``; ``seed`` seeds ``random``."""
    task = SegwayTask.from_kwargs(**env_kwargs)
    if name == "lqr":
        return controllers.lqr(task)
    if name == "lqr_delay":
        return controllers.lqr_delay(task)
    if name == "lqg":
        return estimation.lqg(task)
    if name == "mpc":
        from segway_gym.control.planar import mpc  # CasADi is imported only for it

        return mpc.mpc(task)
    if name == "pid":
        return controllers.pd(task)
    if name == "zero":
        return controllers.ZeroPolicy()
    if name == "random":
        return controllers.RandomPolicy(seed)
    raise unknown_policy(name)
