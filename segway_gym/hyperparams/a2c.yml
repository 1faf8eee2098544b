# A2C on Segway-v0: a plain configuration, not tuned (see README "Training").
Segway-v0:
  n_timesteps: 2.0e+5
  n_envs: 16
  policy: MlpPolicy
  normalize: "dict(norm_obs=True, norm_reward=False)"
  n_steps: 8
  gamma: 0.99
  learning_rate: lin_7.0e-4
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64])"
