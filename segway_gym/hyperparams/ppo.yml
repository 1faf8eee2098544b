# PPO on Segway-v0. Tuned with bench/bench_training.py; see README "Training".
# An RL Baselines3 Zoo config: `python -m rl_zoo3.train --algo ppo --env Segway-v0
# --gym-packages segway_gym -conf segway_gym/hyperparams/ppo.yml` and train.py read it alike.
Segway-v0: &segway
  n_timesteps: 2.0e+5
  n_envs: 8
  # An odd actor (segway_gym.rl.symmetric): zero torque at the upright at rest, so no bias
  # leaves the Segway parked away from x = 0. It needs raw observations.
  policy: segway_gym.rl.symmetric.MirrorActorCriticPolicy
  normalize: false
  # Training-only reward shaping; evaluation keeps Segway-v0's own cost. Ten times the
  # position and velocity weights make the slow return to x = 0 worth learning (LQR for
  # these weights costs 1.07x the default LQR on the default cost); 2.5 s episodes, with
  # bootstrapping at the time limit, give four times the starts per step.
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {position_weight: 1.0, velocity_weight: 1.0}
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

# The same configuration, not tuned for the robust env: its best model balances every episode at
# 1.09x LQR's cost (seed 3), but late in training it can fall apart, so keep the best model.
SegwayRobust-v0: *segway

# tune.py's search space (RL Zoo reads only env ids, so it ignores this section). Each key is a
# hyperparameter, a key inside a mapping (policy_kwargs.log_std_init), or an argument of an
# env_wrapper entry (env_wrapper.ShapedReward.position_weight). {low, high} is a float range
# (log: true for a log scale; integer bounds give integers), {choices: [...]} a categorical,
# and schedule: linear turns the value v into lin_v. Centred on the configuration above.
search:
  Segway-v0: &ppo_search
    learning_rate: {low: 3.0e-4, high: 3.0e-3, log: true, schedule: linear}
    n_steps: {choices: [128, 256, 512]}
    batch_size: {choices: [128, 256, 512]}
    n_epochs: {choices: [5, 10, 20]}
    gamma: {choices: [0.99, 0.995, 0.998]}
    gae_lambda: {low: 0.9, high: 0.99}
    clip_range: {choices: [0.1, 0.2, 0.3]}
    policy_kwargs.log_std_init: {low: -2.0, high: 0.0}
    env_wrapper.ShapedReward.position_weight: {low: 0.1, high: 3.0, log: true}
    env_wrapper.ShapedReward.velocity_weight: {low: 0.1, high: 3.0, log: true}
  SegwayRobust-v0: *ppo_search
