# PPO's configurations before the parallel trainer (segway_gym/hyperparams/ppo.yml has today's): a few
# envs and many small updates, SB3's way. They trained the shipped PPO agents (each agent's manifest
# entry in segway_gym/pretrained records its own), and the variants roa/, robust/, history/ and
# asymmetric/ start from them:
#   segway-gym train --algo ppo --hyperparams segway_gym/hyperparams/serial/ppo.yml --out runs/serial
# Segway-v0's was found by tune.py (study ppo-search, 30 trials on training seed 0, trial 27, values
# rounded) and checked on seeds 3-5 with bench/bench_training.py (docs/results.md, "Training").
# An RL Baselines3 Zoo config: `python -m rl_zoo3.train --algo ppo --env Segway-v0
# --gym-packages segway_gym -conf segway_gym/hyperparams/serial/ppo.yml` and train.py read it alike.
Segway-v0: &segway
  n_timesteps: 2.0e+5
  n_envs: 8
  # An odd actor (segway_gym.rl.symmetric): zero torque at the upright at rest, so no bias
  # leaves the Segway parked away from x = 0. It needs raw observations.
  policy: segway_gym.rl.symmetric.MirrorActorCriticPolicy
  normalize: false
  # Training-only reward shaping; evaluation keeps Segway-v0's own cost. Thirty times the
  # position weight makes the slow return to x = 0 worth learning early; 2.5 s episodes, with
  # bootstrapping at the time limit, give four times the starts per step.
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {position_weight: 3.0, velocity_weight: 0.28}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 250}
  n_steps: 256
  batch_size: 128
  n_epochs: 20
  gamma: 0.998
  gae_lambda: 0.98
  learning_rate: lin_4.8e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  # More initial action noise than the hand-tuned -1.0: the parameter that mattered most in the
  # search, and the hand-tuned runs that used -1.0 fell apart late in training on some seeds.
  policy_kwargs: "dict(log_std_init=-0.15, net_arch=[64, 64], activation_fn=nn.Tanh)"

# The hand-tuned configuration that trained the shipped robust agent (segway_gym/pretrained), kept
# as it was so that its figures replay: its best model balances every episode at 1.09x LQR's cost
# (seed 3), but late in training it can fall apart, so keep the best model.
SegwayRobust-v0:
  <<: *segway
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {position_weight: 1.0, velocity_weight: 1.0}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 250}
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_1.0e-3
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64], activation_fn=nn.Tanh)"

# The tracking tasks start from Segway-v0's configuration. Episodes of 5 s: long enough to reach a
# target 2 m away, or a new speed, within one; training starts wider than the task's (the train.py
# section below). On training seeds 3-5 (bench/bench_training.py --env ID) the best models earn
# 0.99-1.02x LQR's return and fall in 0-1 episodes of 100; the speed agent holds its commands less
# precisely than LQR (README "Ride").
SegwayGoto-v0:
  <<: *segway
  n_timesteps: 1.0e+6
  # Three times the alive bonus and the cost cap in training: a target 2 m away already costs the
  # default cap, so a hard lean on the way there cost nothing more, and every seed-5 agent leaned back
  # too hard from one start and fell (README "Ride"). Scoring keeps the task's own reward.
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {velocity_weight: 0.28, alive_bonus: 3.0, max_cost: 3.0}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 500}
  # The actor sees the distance to the target, not the two positions (segway_gym.rl.symmetric.
  # ErrorObservation): every target is then the origin, where the odd actor's torque is exactly zero,
  # so it stops at the target (on seed 3: 100% of the targets reached within 5 cm, against 26%
  # when it saw x and x_target).
  policy_kwargs: "dict(log_std_init=-0.15, net_arch=[64, 64], activation_fn=nn.Tanh,
    features_extractor_class='ErrorObservation', features_extractor_kwargs=dict(command='position',
    scale=[1.0, 1.0, 1.0, 1.0]))"

SegwayVelocity-v0:
  <<: *segway
  n_timesteps: 1.0e+6
  env_wrapper:
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 500}
  # The position does not count, and on an open path it grows to 15 m: the actor sees it a hundred
  # times smaller (a scale keeps the zero, as the odd actor needs).
  policy_kwargs: "dict(log_std_init=-0.15, net_arch=[64, 64], activation_fn=nn.Tanh,
    features_extractor_class='ScaledObservation', features_extractor_kwargs=dict(scale=[100.0, 1.0, 1.0, 1.0, 1.0]))"

# train.py's own settings (RL Zoo reads only env ids, so it ignores this section).
# The two-wheeled envs: no mirror actor (the planar one's symmetry is x -> -x; here the left-right
# mirror also swaps the two wheels), no wrappers (the batch takes none), full 10 s episodes, raw
# observations. A first configuration, not tuned: docs/riding.md has what it reaches.
SegwayTurn-v0: &two_wheel
  n_timesteps: 2.0e+6  # riding's; the path's is 1M (below). At 1M riding's seeds 3-5 reached 97/100/99%.
  n_envs: 16
  policy: MlpPolicy
  normalize: false
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_1.0e-3
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64], activation_fn=nn.Tanh)"

SegwayPath-v0:
  <<: *two_wheel
  n_timesteps: 1.0e+6

# The path's configuration on the robust machine, untuned: the disturbances are the task's.
SegwayPathRobust-v0:
  <<: *two_wheel
  n_timesteps: 1.0e+6

train.py:
  # Training starts twice as wide in tilt and tilt rate as the task's (±0.2 rad, ±0.2 rad/s): the
  # evaluation's hardest starts, a lean of nearly 0.1 rad away from a target 2 m behind, are then
  # inside what the agent trained on. The best model is still chosen on the task's own starts. On
  # seeds 3-5 it took the speed agents from 100/95/99% success to 100/100/100%, and the target
  # agents from 99/99/99% to 100/100/99% (README "Ride").
  SegwayGoto-v0:
    train_env_kwargs: {reset_noise: [0.1, 0.2, 0.1, 0.2]}
  SegwayVelocity-v0:
    train_env_kwargs: {reset_noise: [0.1, 0.2, 0.1, 0.2]}
  # Three times the alive bonus and the cost cap in training, as for SegwayGoto-v0: at the start the
  # speed error alone (1 m/s) costs the task's cap, so with the task's reward staying up earned nothing
  # until the machine was moving, and PPO did not learn to balance in 170k steps (seed 0).
  # On top of that each task's own error weighs more in training than in the score: the task's weights
  # price 5 cm off the path at 0.0025 and 0.1 rad/s of yaw-rate error at 0.005 a step, too little to
  # learn from: with the task's weights, seeds 3-5 followed the path at 4.2-5.6 cm rms (LQR 4.4 cm) and
  # rode at 0.10-0.16 rad/s of yaw-rate error (LQR 0.038). On seed 0, which only tuning uses, 30x the
  # cross-track weight and 4x the heading weight followed at 3.5 cm, and 6x the yaw-rate weight with
  # 2M steps rode at 0.068 rad/s with 99% success (docs/riding.md has the untuned seeds).
  SegwayTurn-v0:
    train_env_kwargs: {alive_bonus: 3.0, max_cost: 3.0, yaw_rate_weight: 3.0}
  SegwayPath-v0: &path_training
    train_env_kwargs: {alive_bonus: 3.0, max_cost: 3.0, cross_track_weight: 30.0, heading_weight: 2.0}
  SegwayPathRobust-v0: *path_training
