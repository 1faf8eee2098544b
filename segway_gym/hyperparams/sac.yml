# SAC on Segway-v0. Tuned with bench/bench_training.py; see README "Training".
Segway-v0:
  n_timesteps: 3.0e+4
  n_envs: 1
  eval_freq: 2000   # SAC peaks and then drifts within 30k steps: evaluate often, keep the best
  # An odd actor (segway_gym.symmetric): zero torque at the upright at rest. It needs an odd
  # activation and observations whose zero is the upright, so a fixed scale, not VecNormalize.
  policy: MirrorSACPolicy
  normalize: false
  policy_kwargs:
    net_arch: [64, 64]
    activation_fn: tanh
    features_extractor_class: ScaledObservation
    features_extractor_kwargs:
      scale: [0.2, 0.05, 0.2, 0.3]   # m, rad, m/s, rad/s: typical while balancing
  # Training-only reward shaping; evaluation keeps Segway-v0's own cost. With these weights
  # the gamma=0.99 LQR optimum costs 1.07x the default LQR on the default cost (1.41x unshaped).
  train_env_kwargs:
    position_weight: 3.0
    velocity_weight: 3.0
    max_episode_steps: 250
  learning_rate: 1.0e-3
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 2   # two updates per env step: the budget is env steps, not compute
  ent_coef: auto
