# PPO with a history of its readings on SegwayRobust-v0 (issue "Seeing through the noise"): the robust
# bias agent's configuration (robust/ppo.yml; tests/rl/test_train.py checks that they agree) with the last
# eight observations as the policy's input (frame_stack, RL Zoo's key: SB3's VecFrameStack), trained on
# the robust machines with their whole sensor 30 times as noisy (the suite's "robust, sensor 30x"), and
# its best model chosen on the heaviest noise cells. What it reaches: docs/results.md, "Agents with memory".
#   python train.py --algo ppo --env SegwayRobust-v0 --hyperparams segway_gym/hyperparams/history/ppo.yml \
#       --out runs/ppo_history
SegwayRobust-v0:
  n_timesteps: 1.0e+6
  n_envs: 8
  frame_stack: 8
  policy: segway_gym.rl.symmetric.MirrorActorCriticPolicy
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
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64], activation_fn=nn.Tanh)"

train.py:
  SegwayRobust-v0:
    # robust/ppo.yml's wide starts, on the sensor of the suite's "robust, sensor 30x" cell: every reading's
    # noise and the encoder's step 30 times the robust default's, the bias at the suite's cap.
    train_env_kwargs: {reset_noise: [2.0, 0.1, 0.1, 0.1], obs_noise: [0.0, 0.09, 0.6, 0.6], tilt_bias: 0.2,
                       position_resolution: 0.045}
    eval_conditions: [robust_sensor_50, sensor_noise_50_robust, imu_noise_50_robust]
