# PPO with an asymmetric critic acting through a Kalman filter on SegwayRobust-v0 (issue "Seeing
# through the noise"): the asymmetric agent's configuration (asymmetric/ppo.yml) with
# observation_filter: kalman. The actor reads, in place of the raw readings, the estimate of x, phi,
# x_dot, phi_dot that lqg's steady-state Kalman filter makes from them (designed for the training
# env's sensor, motor and nominal machine; in evaluation, for each condition's, as lqg's is), and the
# command still in flight; the critic also reads the true state. What it reaches: docs/results.md,
# "Agents with memory".
#   segway-gym train --algo ppo --env SegwayRobust-v0 --hyperparams segway_gym/hyperparams/filtered/ppo.yml \
#       --out runs/ppo_filtered
# RL Baselines3 Zoo knows neither the filter nor the state columns: under it this is a plain PPO.
SegwayRobust-v0:
  # The parallel trainer's: 256 envs x 64 steps a rollout, 10 epochs over minibatches of 2048 (4M steps,
  # about 4 minutes here). On seed 0, which only tuning used, the best model (2.5M steps) balanced 99-100%
  # of every realistic cell of the suite (each axis's first three levels) at 0.0061 per step on the
  # robust default (lqg 0.0064); the configuration of 8 envs that trained pretrained:SegwayRobust-v0/
  # ppo-filtered (1M steps, 24 minutes) is in its manifest entry.
  n_timesteps: 4.0e+6
  n_envs: 256
  policy: segway_gym.rl.asymmetric.AsymmetricMirrorActorCriticPolicy
  normalize: false
  # The task's own weights: the filter takes the bias out, so the stiff position term that held it
  # (position_weight 10, velocity_weight 1 in asymmetric/ppo.yml) is not needed, and it cost the agents
  # 9-31x LQG's cost per step on the light cells. On seed 0, which only tuning used, at 400k steps:
  # the task's weights gave 0.0064 per step on the robust default (LQR 0.0093) and 94-96% on the
  # robust machines with the sensor 50x; the stiff weights gave 0.0085-0.011 and 80-86% (seeds 3, 4).
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {alive_bonus: 2.0}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 250}
  n_steps: 64
  batch_size: 2048
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_1.0e-3
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64], activation_fn=nn.Tanh,
    optimizer_kwargs=dict(eps=1e-5, fused=True))"

train.py:
  SegwayRobust-v0:
    eval_freq: 500000
    checkpoint_freq: 1000000  # each evaluation leaves one to resume from; these are the history
    observation_filter: kalman
    # The history agent's: robust/ppo.yml's wide starts, on the sensor of the suite's "robust, sensor
    # 30x" cell, the best model chosen on the heaviest noise cells.
    train_env_kwargs: {reset_noise: [2.0, 0.1, 0.1, 0.1], obs_noise: [0.0, 0.09, 0.6, 0.6], tilt_bias: 0.2,
                       position_resolution: 0.045}
    eval_conditions: [robust_sensor_50, sensor_noise_50_robust, imu_noise_50_robust]
