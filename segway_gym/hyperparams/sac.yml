# SAC on Segway-v0. Tuned with bench/bench_training.py; see README "Training".
# An RL Baselines3 Zoo config: `python -m rl_zoo3.train --algo sac --env Segway-v0
# --gym-packages segway_gym -conf segway_gym/hyperparams/sac.yml` and train.py read it alike.
Segway-v0: &sac_segway
  # Four envs and one update per four transitions: SAC's updates, not the env, take its time, so the
  # same wall time holds four times the env steps. With one env and two updates per step (30k steps),
  # training seed 123's best model cost 1.86x LQR on the start seed 999, against the 1.5x bar; with
  # these settings 1.21x (README "Training").
  n_timesteps: 1.2e+5
  n_envs: 4
  # An odd actor (segway_gym.rl.symmetric): zero torque at the upright at rest. It needs an
  # odd activation and observations whose zero is the upright, so a fixed scale (m, rad,
  # m/s, rad/s: typical while balancing), not VecNormalize.
  policy: segway_gym.rl.symmetric.ScaledMirrorSACPolicy
  normalize: false
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh, features_extractor_kwargs=dict(scale=[0.2, 0.05, 0.2, 0.3]))"
  # Training-only reward shaping; evaluation keeps Segway-v0's own cost. With these weights
  # the gamma=0.99 LQR optimum costs 1.07x the default LQR on the default cost (1.41x unshaped).
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {position_weight: 3.0, velocity_weight: 3.0}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 250}
  learning_rate: 1.0e-3
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto

# The tracking tasks: Segway-v0's configuration (15 minutes on these 2 cores hold 500k steps of it),
# a longer horizon (gamma 0.995: reaching a target 2 m away takes 3 s), 5 s episodes, and training
# starts twice as wide in tilt as the task's (the train.py section). Checked on training seeds 3-5
# with bench/bench_training.py (README "Ride").
SegwayGoto-v0:
  <<: *sac_segway
  n_timesteps: 5.0e+5
  # Error coordinates, as PPO's goto config: every target is the origin, where the odd actor's torque
  # is exactly zero (segway_gym.rl.symmetric.ErrorObservation).
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh, features_extractor_class='ErrorObservation',
    features_extractor_kwargs=dict(command='position', scale=[1.0, 0.05, 0.5, 0.3]))"
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {velocity_weight: 0.28}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 500}
  gamma: 0.995

SegwayVelocity-v0:
  <<: *sac_segway
  n_timesteps: 3.0e+5
  # The position does not count and grows to 15 m on an open path: a hundred times smaller.
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh, features_extractor_kwargs=dict(scale=[100.0, 0.05, 0.5, 0.3, 0.5]))"
  env_wrapper:
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 500}
  gamma: 0.995

# The two-wheeled envs: a plain MlpPolicy (no mirror actor: ppo.yml says why), no wrappers (the
# batch takes none), raw observations, full 10 s episodes. A first configuration, not tuned: on
# SegwayPath-v0 (seed 3, 300k steps) it balances but learns to stand still (docs/riding.md).
SegwayTurn-v0: &sac_two_wheel
  n_timesteps: 3.0e+5
  n_envs: 4
  policy: MlpPolicy
  normalize: false
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.Tanh)"
  learning_rate: 1.0e-3
  buffer_size: 300000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  tau: 0.01
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto

SegwayPath-v0:
  <<: *sac_two_wheel

# train.py's own settings, which RL Zoo does not read (it evaluates every 10k steps by default;
# pass --eval-freq 2000 to rl_zoo3.train for the same).
train.py:
  Segway-v0:
    eval_freq: 2000   # SAC peaks and then drifts within 30k steps: evaluate often, keep the best
  SegwayGoto-v0:
    eval_freq: 10000
    train_env_kwargs: {reset_noise: [0.1, 0.2, 0.1, 0.2]}  # as PPO's (ppo.yml explains why)
  SegwayVelocity-v0:
    eval_freq: 10000
    train_env_kwargs: {reset_noise: [0.1, 0.2, 0.1, 0.2]}
  # PPO's riding weights (ppo.yml explains why) and 3x the speed weight. On seed 0 SAC then balanced
  # every evaluation episode from 40k steps on and earned 0.98x LQR's return at 160k (PPO: 0.90-0.94x).
  SegwayTurn-v0:
    eval_freq: 10000
    train_env_kwargs: {alive_bonus: 3.0, max_cost: 3.0, yaw_rate_weight: 3.0, speed_weight: 3.0}
  # The path as PPO trains it (ppo.yml), and 3x the speed weight: standing still then costs all of
  # max_cost. On seed 0 (300k steps) SAC then rides instead of standing still, but slowly: 2.1 m in
  # 10 s, 0.60x LQR's return (docs/riding.md). A starting point, not a result.
  SegwayPath-v0:
    eval_freq: 10000
    train_env_kwargs: {alive_bonus: 3.0, max_cost: 3.0, cross_track_weight: 30.0, heading_weight: 2.0,
                       speed_weight: 3.0}

# tune.py's search space (see ppo.yml for the format), centred on the configuration above.
search:
  Segway-v0:
    learning_rate: {low: 3.0e-4, high: 3.0e-3, log: true}
    batch_size: {choices: [128, 256, 512]}
    tau: {low: 0.005, high: 0.05, log: true}
    gamma: {choices: [0.98, 0.99, 0.995]}
    gradient_steps: {choices: [1, 2, 4]}
    env_wrapper.ShapedReward.position_weight: {low: 0.3, high: 10.0, log: true}
    env_wrapper.ShapedReward.velocity_weight: {low: 0.3, high: 10.0, log: true}
