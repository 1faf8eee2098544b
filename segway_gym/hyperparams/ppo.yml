# PPO on every id, trained by segway-gym's BatchPPO (segway_gym.rl.parallel: SB3's PPO with a rollout
# made for large batches) over one native batch of many envs. The settings were searched for the wall
# time from the command's start to the task's bar (bench/bench_time_to_bar.py), on training seeds 0-2
# only; docs/results.md ("Training at the speed of the batch") has the seeds no search used. The
# configurations that trained the shipped agents are in their manifest (segway_gym/pretrained).
# An RL Baselines3 Zoo config: `python -m rl_zoo3.train --algo ppo --env Segway-v0
# --gym-packages segway_gym -conf segway_gym/hyperparams/ppo.yml` and train.py read it alike
# (RL Zoo trains with SB3's own PPO and vec envs: the same algorithm, at its own speed).
Segway-v0: &segway
  n_timesteps: 6.0e+5
  # 128 envs x 64 steps a rollout, 5 epochs over minibatches of 512 at a learning rate five times
  # the old one's: more, smaller updates than a batch of thousands of envs makes. Balancing to within
  # 1.5x LQR's cost is a matter of precise gains, which PPO reaches in updates, not samples: 4096 envs
  # trained three times faster per step and reached the bar later (docs/speed.md).
  n_envs: 128
  # An odd actor (segway_gym.rl.symmetric): zero torque at the upright at rest, so no bias
  # leaves the Segway parked away from x = 0. It needs raw observations.
  policy: segway_gym.rl.symmetric.MirrorActorCriticPolicy
  normalize: false
  # Training-only reward shaping; evaluation keeps Segway-v0's own cost. Sixty times the
  # position weight makes the slow return to x = 0 worth learning early; 2.5 s episodes, with
  # bootstrapping at the time limit, give four times the starts per step.
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {position_weight: 6.0, velocity_weight: 0.3}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 250}
  n_steps: 64
  batch_size: 512
  n_epochs: 5
  gamma: 0.998
  gae_lambda: 0.95
  learning_rate: lin_5.0e-3
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  # fused: torch's one-kernel Adam, a third less time a gradient step at these minibatches.
  policy_kwargs: "dict(log_std_init=-0.2, net_arch=[64, 64], activation_fn=nn.Tanh,
    optimizer_kwargs=dict(eps=1e-5, fused=True))"

# PPO on the robust machine, from the task's readings: Segway-v0's configuration with the shaping and
# the slower learning rate of the hand-tuned one that trained pretrained:SegwayRobust-v0/ppo.
SegwayRobust-v0:
  <<: *segway
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {position_weight: 1.0, velocity_weight: 1.0}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 250}
  gamma: 0.995
  learning_rate: lin_3.0e-3
  policy_kwargs: "dict(log_std_init=-1.0, net_arch=[64, 64], activation_fn=nn.Tanh,
    optimizer_kwargs=dict(eps=1e-5, fused=True))"

# The tracking tasks keep the serial configuration they were checked with (8 envs x 256 steps, 20
# epochs over minibatches of 128), not yet searched for the parallel trainer. Episodes of 5 s: long
# enough to reach a target 2 m away, or a new speed, within one; training starts wider than the
# task's (the train.py section below). On training seeds 3-5 (bench/bench_training.py --env ID) the
# best models earn 0.99-1.02x LQR's return and fall in 0-1 episodes of 100; the speed agent holds its
# commands less precisely than LQR (docs/riding.md).
SegwayGoto-v0: &tracking
  <<: *segway
  n_timesteps: 1.0e+6
  n_envs: 8
  n_steps: 256
  batch_size: 128
  n_epochs: 20
  gae_lambda: 0.98
  learning_rate: lin_4.8e-4
  # Three times the alive bonus and the cost cap in training: a target 2 m away already costs the
  # default cap, so a hard lean on the way there cost nothing more, and every seed-5 agent leaned back
  # too hard from one start and fell (README "Ride"). Scoring keeps the task's own reward.
  env_wrapper:
    - segway_gym.envs.wrappers.ShapedReward: {velocity_weight: 0.28, alive_bonus: 3.0, max_cost: 3.0}
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 500}
  # The actor sees the distance to the target, not the two positions (segway_gym.rl.symmetric.
  # ErrorObservation): every target is then the origin, where the odd actor's torque is exactly zero,
  # so it stops at the target (on seed 3: 100% of the targets reached within 5 cm, against 26%
  # when it saw x and x_target).
  policy_kwargs: "dict(log_std_init=-0.15, net_arch=[64, 64], activation_fn=nn.Tanh,
    features_extractor_class='ErrorObservation', features_extractor_kwargs=dict(command='position',
    scale=[1.0, 1.0, 1.0, 1.0]))"

SegwayVelocity-v0:
  <<: *tracking
  env_wrapper:
    - segway_gym.envs.wrappers.ShorterEpisodes: {max_episode_steps: 500}
  # The position does not count, and on an open path it grows to 15 m: the actor sees it a hundred
  # times smaller (a scale keeps the zero, as the odd actor needs).
  policy_kwargs: "dict(log_std_init=-0.15, net_arch=[64, 64], activation_fn=nn.Tanh,
    features_extractor_class='ScaledObservation', features_extractor_kwargs=dict(scale=[100.0, 1.0, 1.0, 1.0, 1.0]))"

# The two-wheeled envs: no mirror actor (the planar one's symmetry is x -> -x; here the left-right
# mirror also swaps the two wheels), no wrappers (the batch takes none), full 10 s episodes, raw
# observations. Riding: 256 envs x 128 steps a rollout, 3 epochs over minibatches of 2048, with SB3's
# early stop of an update's epochs once its KL passes 1.5 x target_kl.
SegwayTurn-v0: &two_wheel
  n_timesteps: 1.6e+7
  n_envs: 256
  policy: MlpPolicy
  normalize: false
  n_steps: 128
  batch_size: 2048
  n_epochs: 3
  gamma: 0.98
  gae_lambda: 0.94
  learning_rate: lin_1.2e-3
  target_kl: 0.02
  clip_range: 0.2
  ent_coef: 0.0
  max_grad_norm: 0.5
  policy_kwargs: "dict(log_std_init=-0.67, net_arch=[64, 64], activation_fn=nn.Tanh,
    optimizer_kwargs=dict(eps=1e-5, fused=True))"

# The path: 1024 envs x 64 steps a rollout, 5 epochs over minibatches of 4096, ReLU (tanh costs torch
# 3.5 ns an element here, ReLU 0.2: a third of an update's time; the path has no odd actor to keep).
SegwayPath-v0: &path
  <<: *two_wheel
  n_timesteps: 1.2e+7
  n_envs: 1024
  n_steps: 64
  batch_size: 4096
  n_epochs: 5
  gamma: 0.995
  gae_lambda: 0.975
  learning_rate: lin_1.0e-3
  target_kl: null
  policy_kwargs: "dict(log_std_init=-1.3, net_arch=[64, 64], activation_fn=nn.ReLU,
    optimizer_kwargs=dict(eps=1e-5, fused=True))"

# The path's configuration on the robust machine, not searched: the disturbances are the task's.
SegwayPathRobust-v0:
  <<: *path

# train.py's own settings (RL Zoo reads only env ids, so it ignores this section).
train.py:
  # An evaluation every 20k steps (under a second of training): the bar comes within a few of them.
  Segway-v0:
    eval_freq: 20000
  SegwayRobust-v0:
    eval_freq: 50000
  # Training starts twice as wide in tilt and tilt rate as the task's (±0.2 rad, ±0.2 rad/s): the
  # evaluation's hardest starts, a lean of nearly 0.1 rad away from a target 2 m behind, are then
  # inside what the agent trained on. The best model is still chosen on the task's own starts. On
  # seeds 3-5 it took the speed agents from 100/95/99% success to 100/100/100%, and the target
  # agents from 99/99/99% to 100/100/99% (README "Ride").
  SegwayGoto-v0:
    train_env_kwargs: {reset_noise: [0.1, 0.2, 0.1, 0.2]}
  SegwayVelocity-v0:
    train_env_kwargs: {reset_noise: [0.1, 0.2, 0.1, 0.2]}
  # Three times the alive bonus and the cost cap in training, as for SegwayGoto-v0: at the start the
  # speed error alone (1 m/s) costs the task's cap, so with the task's reward staying up earned nothing
  # until the machine was moving, and PPO did not learn to balance in 170k steps (seed 0).
  # On top of that each task's own error weighs more in training than in the score: the task's weights
  # price 5 cm off the path at 0.0025 and 0.1 rad/s of yaw-rate error at 0.005 a step, too little to
  # learn from: with the task's weights, seeds 3-5 followed the path at 4.2-5.6 cm rms (LQR 4.4 cm) and
  # rode at 0.10-0.16 rad/s of yaw-rate error (LQR 0.038). On seed 0, which only tuning uses, 30x the
  # cross-track weight and 4x the heading weight followed at 3.5 cm, and 6x the yaw-rate weight with
  # 2M steps rode at 0.068 rad/s with 99% success (docs/riding.md has the untuned seeds). The parallel
  # trainer's search (seed 0) followed the path best with 95x the cross-track weight and 2.2x the
  # heading weight, and rode best with 1.9x the yaw-rate weight and 0.64x the speed weight. The
  # two-wheeled bars are on 100 episodes: so are the evaluations, every 500k steps (about 10 s of
  # training). Each evaluation leaves a checkpoint to resume from, so the periodic ones (which at
  # 50k steps came every rollout: 242 files, 56 MB in a 12M-step run) are kept for every 2M steps.
  SegwayTurn-v0:
    train_env_kwargs: {alive_bonus: 3.0, max_cost: 3.0, yaw_rate_weight: 1.9, speed_weight: 0.64}
    eval_freq: 500000
    eval_episodes: 100
    checkpoint_freq: 2000000
  SegwayPath-v0: &path_training
    train_env_kwargs: {alive_bonus: 3.0, max_cost: 3.0, cross_track_weight: 95.0, heading_weight: 1.1}
    eval_freq: 500000
    eval_episodes: 100
    checkpoint_freq: 2000000
  SegwayPathRobust-v0: *path_training

# tune.py's search space (RL Zoo reads only env ids, so it ignores this section). Each key is a
# hyperparameter, a key inside a mapping (policy_kwargs.log_std_init), or an argument of an
# env_wrapper entry (env_wrapper.ShapedReward.position_weight). {low, high} is a float range
# (log: true for a log scale; integer bounds give integers), {choices: [...]} a categorical,
# and schedule: linear turns the value v into lin_v. Centred on the configuration above.
search:
  # The ranges the packaged configurations were found in (an Optuna search of the wall time to each
  # task's bar, on seeds 0-2 for Segway-v0 and seed 0 for the two-wheeled ids; docs/results.md).
  Segway-v0: &ppo_search
    n_envs: {choices: [32, 64, 128, 256]}
    n_steps: {choices: [32, 64, 128]}
    batch_size: {choices: [512, 1024, 2048]}
    n_epochs: {choices: [5, 10, 20]}
    learning_rate: {low: 2.0e-3, high: 2.0e-2, log: true, schedule: linear}
    gamma: {choices: [0.99, 0.995, 0.998]}
    gae_lambda: {low: 0.9, high: 0.99}
    clip_range: {choices: [0.1, 0.2, 0.3]}
    policy_kwargs.log_std_init: {low: -1.0, high: 0.0}
    env_wrapper.ShapedReward.position_weight: {low: 0.3, high: 10.0, log: true}
    env_wrapper.ShapedReward.velocity_weight: {low: 0.03, high: 1.0, log: true}
  SegwayRobust-v0: *ppo_search
  # The two-wheeled envs have no wrappers to shape; the space is the algorithm's own, and the weight of
  # each task's own error in training (train.py's train_env_kwargs above).
  SegwayTurn-v0:
    n_envs: &two_wheel_n_envs {choices: [256, 512, 1024]}
    n_steps: &two_wheel_n_steps {choices: [32, 64, 128]}
    batch_size: &two_wheel_batch_size {choices: [2048, 4096, 8192]}
    n_epochs: &two_wheel_n_epochs {choices: [3, 5, 10]}
    learning_rate: &two_wheel_learning_rate {low: 3.0e-4, high: 3.0e-3, log: true, schedule: linear}
    gamma: &two_wheel_gamma {choices: [0.98, 0.99, 0.995]}
    gae_lambda: &two_wheel_gae_lambda {low: 0.9, high: 0.98}
    target_kl: &two_wheel_target_kl {choices: [null, 0.02, 0.05]}
    policy_kwargs.log_std_init: &two_wheel_log_std {low: -1.5, high: -0.5}
    train_env_kwargs.yaw_rate_weight: {low: 1.0, high: 30.0, log: true}
    train_env_kwargs.speed_weight: {low: 0.5, high: 5.0, log: true}
  SegwayPath-v0: &ppo_path_search
    n_envs: *two_wheel_n_envs
    n_steps: *two_wheel_n_steps
    batch_size: *two_wheel_batch_size
    n_epochs: *two_wheel_n_epochs
    learning_rate: *two_wheel_learning_rate
    gamma: *two_wheel_gamma
    gae_lambda: *two_wheel_gae_lambda
    target_kl: *two_wheel_target_kl
    policy_kwargs.log_std_init: *two_wheel_log_std
    train_env_kwargs.cross_track_weight: {low: 10.0, high: 100.0, log: true}
    train_env_kwargs.heading_weight: {low: 0.5, high: 5.0, log: true}
  SegwayPathRobust-v0: *ppo_path_search
