Segway-v0:
  n_timesteps: 2.0e+5
  n_envs: 16
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  n_steps: 8
  gamma: 0.99
  learning_rate: lin_7.0e-4
  ent_coef: 0.0
  policy_kwargs:
    log_std_init: -1.0
    net_arch: [64, 64]
