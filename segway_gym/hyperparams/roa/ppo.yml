# PPO on Segway-v0 for a larger region of attraction (README "Evaluate"): ppo.yml's Segway-v0 entry
# (tests/rl/test_train.py checks that they agree), trained from starts across the whole map that
# evaluate.py draws (|phi0| up to the 0.5 rad tilt limit, |phi_dot0| up to 2.5 rad/s), with twice
# the alive bonus and the cost cap in training, half the epochs per update, and with its best
# model chosen on the map.
# Each evaluation scores the 20 nominal starts, as any run's, then every other point of the 41 x 41
# map; the best model is the one with the most of the map among those that balance every nominal
# start. An RL Baselines3 Zoo config too (it ignores the train.py section):
#   python train.py --algo ppo --hyperparams segway_gym/hyperparams/roa/ppo.yml --out runs/ppo_roa
Segway-v0:
  n_timesteps: 4.0e+5
  n_envs: 8
  policy: segway_gym.rl.symmetric.MirrorActorCriticPolicy
  normalize: false
  # A recovery from the map's far starts passes through states whose cost is over the default cap
  # (1 a step, as much as the alive bonus), where a fall costs no more than staying up: a larger cap
  # and bonus make staying up worth it there. On seed 5, 2 took the map from 65% to 84% (README
  # "Evaluate" has 1, 2 and 3 on seeds 3-5).
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {position_weight: 3.0, velocity_weight: 0.28, alive_bonus: 2.0,
                                              max_cost: 2.0}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 250}
  n_steps: 256
  batch_size: 128
  # Half Segway-v0's epochs per update: each update moves the policy less, so the map, which swings by
  # several points between evaluations, swings less (with 20, seed 4's best model covered 80.1%).
  n_epochs: 10
  gamma: 0.998
  gae_lambda: 0.98
  learning_rate: lin_4.8e-4
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-0.15, net_arch=[64, 64], activation_fn=nn.Tanh)"

train.py:
  Segway-v0:
    train_env_kwargs: {reset_noise: [0.1, 0.5, 0.1, 2.5]}
    eval_roa: true
    eval_freq: 2500  # the map changes much from one evaluation to the next: look four times as often
