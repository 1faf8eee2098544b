"""A steady-state Kalman filter's step and a delay's actions in flight, as pure functions of numpy arrays.

The filter's design (its model and gains, from the task's declared sensor and
motor) is :func:`segway_gym.control.planar.estimation.kalman_design`; what it does each
step is here, once, for everything that runs it: ``lqg`` and the filtered
agents' front end in evaluation and training
(:class:`~segway_gym.control.planar.estimation.SteadyStateKalman`), and an exported
filtered policy (:class:`~segway_gym.export.policy.ExportedPolicy`), whose
ONNX graph and C source write the same three lines in their own languages.
Each function works on a batch: one row per env.

>>> import numpy as np
>>> gain, start_gain, c = np.full((1, 1), 0.5), np.eye(1), np.eye(1)
>>> estimate = update(np.zeros((2, 1)), np.array([[1.0], [1.0]]), np.array([True, False]), gain, start_gain, c)
>>> estimate.tolist()      # a first reading is taken against the starts' prior; a later one halfway
[[1.0], [0.5]]
>>> in_flight, command = shift(np.array([[0.1, 0.2]]), np.array([0.3]))
>>> in_flight.tolist(), command.tolist()
([[0.3, 0.1]], [0.2])
"""

from __future__ import annotations

import numpy as np


def update(estimate: np.ndarray, reading: np.ndarray, first: np.ndarray, gain: np.ndarray, start_gain: np.ndarray,
           c: np.ndarray) -> np.ndarray:
    """The estimate z+ (N, n) after this step's readings y (N, 4): z + gain·(y - c·z) in general, and
    start_gain·y where ``first`` (N,) marks an episode's first reading (the prior of a start instead of z)."""
    steady = estimate + (reading - estimate @ c.T) @ gain.T
    return np.where(np.asarray(first)[:, None], reading @ start_gain.T, steady)


def predict(estimate: np.ndarray, command: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The estimate one step on (N, n), under the (N,) commands the motors get during the step: a·z + b·c."""
    return estimate @ a.T + command[:, None] * b.reshape(-1)


def shift(in_flight: np.ndarray, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(in flight, commands)``: the (N, delay) actions still in flight, newest first, after this step's (N,)
    ``actions`` join them, and the commands the motors get this step (the oldest; the actions themselves without
    a delay)."""
    if in_flight.shape[1] == 0:
        return in_flight, np.array(actions, dtype=in_flight.dtype)
    return np.concatenate([actions[:, None], in_flight[:, :-1]], axis=1).astype(in_flight.dtype), in_flight[:, -1]
