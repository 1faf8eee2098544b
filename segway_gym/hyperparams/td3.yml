# TD3 on Segway-v0: a plain configuration, not tuned (see README "Training").
Segway-v0:
  n_timesteps: 3.0e+4
  n_envs: 1
  policy: MlpPolicy
  normalize: false
  learning_rate: 1.0e-3
  buffer_size: 100000
  batch_size: 256
  learning_starts: 1000
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  noise_type: normal
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
