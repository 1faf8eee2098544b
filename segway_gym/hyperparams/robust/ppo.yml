# PPO on SegwayRobust-v0 trained to hold a large IMU tilt bias (README "Robustness"): ppo.yml's
# SegwayRobust-v0 entry (tests/rl/test_train.py checks that they agree) with a stiffer position term, a
# larger alive bonus and training starts across the track, and with its best model chosen on two of
# the robustness suite's conditions. An RL Baselines3 Zoo config too (RL Zoo ignores the train.py
# section, and with it the wide starts):
#   python train.py --algo ppo --env SegwayRobust-v0 --hyperparams segway_gym/hyperparams/robust/ppo.yml --out runs/ppo_robust
SegwayRobust-v0:
  n_timesteps: 3.0e+5
  n_envs: 8
  policy: segway_gym.rl.symmetric.MirrorActorCriticPolicy
  normalize: false
  # With a bias b on the IMU the Segway comes to rest where the position term cancels the tilt term,
  # x = -(K_phi / K_x) b: LQR's ratio of 15.6 m/rad puts a 0.2 rad bias 3.1 m away, past the track's
  # end. Ten times the robust entry's position weight stiffens K_x. A bias or noise also puts the
  # position cost above the cap for good, where a step costs the alive bonus and staying up would earn
  # nothing; an alive bonus of 2 keeps it worth at least 1 a step.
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
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64], activation_fn=nn.Tanh)"

train.py:
  SegwayRobust-v0:
    # Starts anywhere within 2 m of the middle of the track: in 2.5 s training episodes from the
    # middle, a policy that drifts slowly never meets the track's end, and learns to drift (it
    # balanced every training episode and none of the 10 s evaluations).
    # A curriculum growing the bias to ±0.2 rad (curriculum: {tilt_bias: 0.2, until: 0.7}) held the
    # bias as well, with more falls under 500 N pushes (79-97% against 98-100%): not needed.
    train_env_kwargs: {reset_noise: [2.0, 0.1, 0.1, 0.1]}
    eval_conditions: [imu_noise_50_robust, tilt_bias_0_2_rad]
