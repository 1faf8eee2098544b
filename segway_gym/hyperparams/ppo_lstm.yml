# RecurrentPPO (sb3-contrib; RL Baselines3 Zoo's ppo_lstm): an LSTM between the readings and the
# actor, its state reset at each episode's start, so that the policy can filter what it reads
# (issue "Seeing through the noise"). RL Zoo reads this file alike:
#   python -m rl_zoo3.train --algo ppo_lstm --env SegwayRobust-v0 --gym-packages segway_gym \
#       -conf segway_gym/hyperparams/ppo_lstm.yml
# A first configuration, not tuned: docs/results.md, "Agents with memory", has what it reaches.
# The training setup of the history agent (history/ppo.yml): the same shaping and episodes, raw
# observations, PPO's settings; no mirror actor (sb3-contrib's recurrent policy is its own).
SegwayRobust-v0:
  n_timesteps: 1.0e+6
  n_envs: 8
  policy: MlpLstmPolicy
  normalize: false
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {position_weight: 10.0, velocity_weight: 1.0, alive_bonus: 2.0}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 250}
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_1.0e-3
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64], activation_fn=nn.Tanh, lstm_hidden_size=64,
    enable_critic_lstm=True)"

# The perfect machine, as a starting point: Segway-v0's episodes and shaping (ppo.yml), an LSTM of 32.
Segway-v0:
  n_timesteps: 2.0e+5
  n_envs: 8
  policy: MlpLstmPolicy
  normalize: false
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {position_weight: 3.0, velocity_weight: 0.28}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 250}
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.998
  gae_lambda: 0.98
  learning_rate: lin_5.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-0.5, net_arch=[64, 64], activation_fn=nn.Tanh, lstm_hidden_size=32)"

train.py:
  SegwayRobust-v0:
    # The history agent's: robust/ppo.yml's wide starts, on the sensor of the suite's "robust, sensor
    # 30x" cell, the best model chosen on the heaviest noise cells.
    train_env_kwargs: {reset_noise: [2.0, 0.1, 0.1, 0.1], obs_noise: [0.0, 0.09, 0.6, 0.6], tilt_bias: 0.2,
                       position_resolution: 0.045}
    eval_conditions: [robust_sensor_50, sensor_noise_50_robust, imu_noise_50_robust]

# tune.py's search space: PPO's, and the LSTM's width.
search:
  SegwayRobust-v0: &ppo_lstm_search
    learning_rate: {low: 3.0e-4, high: 3.0e-3, log: true, schedule: linear}
    n_steps: {choices: [128, 256, 512]}
    n_epochs: {choices: [5, 10, 20]}
    gamma: {choices: [0.99, 0.995, 0.998]}
    gae_lambda: {low: 0.9, high: 0.99}
    policy_kwargs.log_std_init: {low: -1.5, high: 0.0}
    policy_kwargs.lstm_hidden_size: {choices: [32, 64, 128]}
  Segway-v0: *ppo_lstm_search
