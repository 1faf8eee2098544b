# PPO as a residual policy on lqg, on SegwayRobust-v0 (issue "Seeing through the noise"): filtered/ppo.yml with
# lqg_residual. The actor reads lqg's Kalman filter's estimate, as the filtered agent does, and its action is
# added, times lqg_residual, to lqg's own on that estimate: a network of zeros is lqg, so training starts from
# the classical contender and learns what the linear nominal design misses. What it reaches: docs/results.md,
# "A residual on LQG".
#   segway-gym train --algo ppo --env SegwayRobust-v0 --hyperparams segway_gym/hyperparams/residual/ppo.yml \
#       --out runs/ppo_residual
# RL Baselines3 Zoo knows neither the filter nor the residual: under it this is a plain PPO.
SegwayRobust-v0:
  # filtered/ppo.yml's parallel settings (256 envs x 64 steps a rollout, 10 epochs over minibatches of
  # 2048, 4M steps), not searched for the residual; the configuration of 8 envs that trained
  # pretrained:SegwayRobust-v0/ppo-residual (1M steps) is in its manifest entry.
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
    # Half the action range: room to correct lqg anywhere, not to replace it outright (0.25 was no better).
    lqg_residual: 0.5
    # No train_env_kwargs: the robust default's own starts and sensor. lqg already copes with heavy noise by
    # its filter; what a residual can add is on the machines and starts it meets most. Tuned on seed 0 only
    # (100 starts of seed 100): trained so, its best model (860k steps) paid 0.00615 per step on the robust
    # default (lqg 0.00636) and balanced lqg's share or more of the 50x cells. From filtered/ppo.yml's wide
    # starts on the 30x sensor the residual paid 0.00664; from the wide starts alone it drifted after 250k
    # steps to 4x lqg's cost on seeds 3-5 (docs/results.md).
    eval_conditions: [robust_sensor_50, sensor_noise_50_robust, imu_noise_50_robust]
