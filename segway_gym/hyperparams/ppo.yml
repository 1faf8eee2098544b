# PPO on Segway-v0. Tuned with bench/bench_training.py; see README "Training".
Segway-v0:
  n_timesteps: 2.0e+5
  n_envs: 16
  policy: MlpPolicy
  normalize: {norm_obs: true, norm_reward: false}
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.995
  gae_lambda: 0.95
  learning_rate: lin_1.0e-3
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs:
    log_std_init: -1.0
    net_arch: [64, 64]
    activation_fn: tanh
