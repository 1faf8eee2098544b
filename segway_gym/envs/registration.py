"""The registered env ids and the realistic disturbance set of ``SegwayRobust-v0``.

Where each figure of :data:`ROBUST_DEFAULTS` comes from is in ``docs/physics.md``
("The robust default"); in short, a Segway PT with riders from 50 to 120 kg, a
MEMS IMU mounted to within about a degree, a 1024-count wheel encoder, a motor
drive with a 20 ms torque response and one control step of latency, and a
passer-by's shove every few seconds.
"""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

from segway_gym.envs.core.contract import MAX_EPISODE_STEPS
from segway_gym.envs.core.family import Family
from segway_gym.envs.planar.task import STATE_NAMES
from segway_gym.sim import two_wheel

ROBUST_DEFAULTS = {
    # A 35 kg chassis with a 50-120 kg rider; the joint centre of gravity 0.7-0.9 m above the axle
    # (rider height), so l = 1.4-1.8 m; the body inertia about C as a rod m l^2 / 12 over those ranges.
    "param_ranges": {
        "body_mass": [85.0, 155.0],
        "body_length": [1.4, 1.8],
        "body_inertia": [14.0, 42.0],
        "wheel_radius": [0.23, 0.25],  # tyre pressure and wear, ±4 %
        "max_torque": [180.0, 220.0],  # battery charge, ±10 %
    },
    # A wheel encoder gives x in 1.5 mm counts (no further noise); a fused IMU tilt with about 0.2°
    # of noise, a gyro rate with 0.02 rad/s, and x_dot from encoder differences with 0.02 m/s.
    "obs_noise": [0.0, 0.003, 0.02, 0.02],
    "tilt_bias": 0.02,  # rad, about 1.1°: the IMU's mounting and calibration
    "position_resolution": 0.0015,  # m: 2·pi·0.24 m / 1024 counts
    "motor_time_constant": 0.02,  # s: the drive's current loop and the winding's L/R
    "action_delay": 1,  # one 10 ms control step between sensing and the torque it commands
    "torque_noise": 4.0,  # N·m: 2 % of the motor limit, current ripple
    "push_rate": 0.2,  # one shove every 5 s on average
    "push_force": [50.0, 150.0],  # N, a person's push
    "push_duration": 0.2,  # s
    "observe_actions": 1,  # the command still in flight, which the delay hides
}
"""The keyword arguments that ``SegwayRobust-v0`` adds to ``Segway-v0``."""

VELOCITY_DEFAULTS = {
    "command": "velocity",
    "command_range": [-1.5, 1.5],  # m/s: a walking to a jogging pace, either way
    "command_hold": [2.0, 4.0],  # s: a rider changes pace every few seconds
    "track_limit": 1e6,  # m: an open path; 10 s at 1.5 m/s is 15 m
    "position_weight": 0.0,  # where it is does not matter, only how fast it goes
    "velocity_weight": 1.0,  # per (m/s)² of speed error: 0.5 m/s off costs as much as 0.16 rad of tilt
}
"""The keyword arguments that ``SegwayVelocity-v0`` adds to ``Segway-v0``: ride at the commanded speed."""

GOTO_DEFAULTS = {
    "command": "position",
    "command_range": [-2.0, 2.0],  # m: targets inside the 3 m track, with room to brake
    "command_hold": [10.0, 10.0],  # s: one target per 10 s episode (shorter holds move it mid-episode)
    "position_weight": 0.25,  # per m² of distance to the target: 2 m away costs max_cost (1)
}
"""The keyword arguments that ``SegwayGoto-v0`` adds to ``Segway-v0``: go to the target and stop there."""

DEFAULT_ENV_ID = "Segway-v0"
"""The task wherever none is named: what a policy, a run or a command line is about by default."""

ENV_DEFAULTS = {DEFAULT_ENV_ID: {}, "SegwayRobust-v0": ROBUST_DEFAULTS, "SegwayVelocity-v0": VELOCITY_DEFAULTS,
                "SegwayGoto-v0": GOTO_DEFAULTS}
"""Each registered env id and the keyword arguments it adds to ``Segway-v0``."""

ENV_IDS = tuple(ENV_DEFAULTS)
"""The planar env ids: one wheel, one motor, on a track (what training, evaluation and the baselines serve)."""

PATH_DEFAULTS = {
    "goal": "path",
    # Starts up to 0.2 m off the path and 0.1 rad off its heading, so that every episode begins by joining it.
    "reset_noise": [0.0, 0.2, 0.1, 0.1, 0.1, 0.1, 0.1],
}
"""The keyword arguments of ``SegwayPath-v0``: follow a path on the floor."""

TWO_WHEEL_ROBUST_DEFAULTS = {
    # SegwayRobust-v0's machines and sensors, on two wheels: the same riders (50-120 kg, the centre of gravity
    # 0.7-0.9 m above the axle), the body's roll inertia ranging as its pitch inertia (a body as wide as deep),
    # its yaw inertia with the rider's mass; each motor half of the planar motor's range. Both tyres draw one
    # radius: a left/right mismatch (wheel_radius_difference) is not drawn, so that the episodes stay as they were.
    "param_ranges": {
        "body_mass": [85.0, 155.0],
        "body_height": [0.7, 0.9],
        "body_pitch_inertia": [14.0, 42.0],
        "body_roll_inertia": [14.0, 42.0],
        "body_yaw_inertia": [1.5, 3.5],
        "wheel_radius": [0.23, 0.25],
        "max_torque": [90.0, 110.0],
    },
    # The IMU's tilt (0.2°) and pitch rate, the gyro's yaw rate and the encoders' speed, each with the planar
    # robust default's noise, and its IMU mounting bias.
    "obs_noise": [0.003, 0.02, 0.02, 0.02],
    "tilt_bias": 0.02,
    "motor_time_constant": 0.02,  # s, each drive's torque response
    "action_delay": 1,  # one 10 ms control step
    "torque_noise": 2.0,  # N·m: 2 % of each motor's limit
    "push_rate": 0.2,  # a shove every 5 s on average, now from any side
    "push_force": [50.0, 150.0],
    "push_duration": 0.2,
    "observe_actions": 1,
}
"""The keyword arguments that ``SegwayPathRobust-v0`` adds to ``SegwayPath-v0``: SegwayRobust-v0's disturbances on
two wheels (``docs/physics.md``, "The robust two-wheeled machine")."""

TWO_WHEEL_DEFAULTS = {"SegwayTurn-v0": {"goal": "ride"}, "SegwayPath-v0": PATH_DEFAULTS,
                      "SegwayPathRobust-v0": {**PATH_DEFAULTS, **TWO_WHEEL_ROBUST_DEFAULTS}}
"""Each two-wheeled env id (:class:`~segway_gym.envs.TwoWheelEnv`) and its keyword arguments."""

TWO_WHEEL_ENV_IDS = tuple(TWO_WHEEL_DEFAULTS)
"""The two-wheeled env ids: two wheels, two motors, on a floor."""

PLANAR = Family("planar", ENV_DEFAULTS, env="segway_gym.envs.planar.env:SegwayEnv",
                batch="segway_gym.envs.planar.vector:SegwayVectorEnv", task="segway_gym.envs.planar.task:SegwayTask",
                state_names=STATE_NAMES, evaluations=frozenset({"eval_roa", "eval_conditions", "curriculum"}),
                observation_filter=True, batch_wrappers=True)
"""The Segway on a track (``docs/physics.md``): one wheel, one motor, the state (x, phi, x_dot, phi_dot)."""
TWO_WHEEL = Family("two_wheel", TWO_WHEEL_DEFAULTS, env="segway_gym.envs.two_wheel.env:TwoWheelEnv",
                   batch="segway_gym.envs.two_wheel.vector:TwoWheelVectorEnv",
                   task="segway_gym.envs.two_wheel.task:TwoWheelTask", state_names=two_wheel.STATE_NAMES,
                   env_backends=("python", "numba"))
"""The two-wheeled Segway on a floor (``docs/physics.md``, "The two-wheeled Segway"): it turns by the difference
of its wheel torques."""
FAMILIES = (PLANAR, TWO_WHEEL)
"""Every model family, in the order their ids are listed."""
ALL_ENV_IDS = tuple(env_id for family in FAMILIES for env_id in family.ids)
"""Every env id this package registers, family by family."""

ENV_SUMMARIES = {
    DEFAULT_ENV_ID: "the perfect machine: known parameters, exact state, instant torque; balance at the origin",
    "SegwayRobust-v0": "a real one: each episode's machine drawn, a noisy biased IMU, an encoder, a lagging, late, "
                       "noisy motor, pushes",
    "SegwayVelocity-v0": "ride it: reach and hold the wheel speed a rider asks for, which changes every 2-4 s",
    "SegwayGoto-v0": "go to a target on the track and stop there",
    "SegwayTurn-v0": "two wheels, two motors, on a floor: ride at the speed and yaw rate a rider asks for",
    "SegwayPath-v0": "two wheels, two motors, on a floor: follow a smooth path drawn for each episode",
    "SegwayPathRobust-v0": "the path on a real two-wheeled machine: drawn machines, noisy sensors, lagging, late, "
                           "noisy motors, pushes from any side",
}
"""One line on what each registered id is: the docs' env pages, the README's table, ``segway-gym envs``."""


def register_envs() -> None:
    """Register every family's env ids (idempotent: importing the package twice registers once)."""
    for family in FAMILIES:
        for env_id, kwargs in family.defaults.items():
            if env_id not in registry:
                register(id=env_id, kwargs=dict(kwargs), entry_point=family.env, vector_entry_point=family.batch,
                         max_episode_steps=MAX_EPISODE_STEPS)


def family_of(env_id: str | None) -> Family:
    """The family of a registered id (None: the default task's, :data:`DEFAULT_ENV_ID`); ValueError naming the
    ids otherwise."""
    env_id = DEFAULT_ENV_ID if env_id is None else env_id
    for family in FAMILIES:
        if env_id in family.defaults:
            return family
    raise ValueError(f"unknown env id {env_id!r}: use one of {', '.join(ALL_ENV_IDS)}")


def batch_class(env_id: str | None):
    """The native batch of ``env_id``'s family (:func:`family_of`: None is the default task's)."""
    return family_of(env_id).batch_class()


def env_kwargs(env_id: str, overrides: dict | None = None) -> dict:
    """The keyword arguments of a registered Segway env id, with ``overrides`` on top."""
    family_of(env_id)  # a one-line error for an id of no family
    return {**registry[env_id].kwargs, **(overrides or {})}
