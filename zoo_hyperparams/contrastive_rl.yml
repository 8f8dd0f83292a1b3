# ContrastiveRL hyperparameters, in rl-baselines3-zoo format:
#   python -m sb3_contrastive.zoo train --algo contrastive_rl --env FetchReach-v4 -conf zoo_hyperparams/contrastive_rl.yml
# Unlisted arguments keep the algorithm's defaults, which are the paper's Table 2 (state-based, online):
# batch 256, lr 3e-4, gamma 0.99, buffer 1e6, 10,000 random-action steps, train-collect interval 16
# with 16 gradient steps, repr_dim 64, hidden (256, 256), actor min std 1e-6, no entropy term,
# random goals for the actor.
# monitor_kwargs puts is_success in monitor.csv (rl_zoo3 only does so by itself for the old gym robotics).

FetchReach-v4:
  n_timesteps: !!float 3e4
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  # 10,000 random steps (Table 2) would spend a third of this budget on a task that random
  # exploration already covers: the arm learns from its first episodes.
  learning_starts: 1000
  # JaxGCRL's recipe (sb3_contrastive.crl.JAXGCRL): on the ladder's FetchReach rung it reaches 0.9 any-step success
  # in fewer env steps than the paper's binary NCE and SAC + HER (benchmarks/experiments/ladder_reach.md). Its
  # learned alpha (target -0.5 dim(a)) keeps the actor's std from collapsing, where with alpha = 0 success swings
  # late in training.
  loss: 'cpc'
  logsumexp_coef: 0.1
  ent_coef: 'auto'
  target_entropy: 'auto_0.5'
  random_goal_fraction: 0.0
  policy_kwargs: "dict(energy='l2', activation_fn=nn.SiLU)"
  # A reach horizon: future goals ~10 steps ahead, so that passing through the goal scores less than staying
  # (gamma 0.9 keeps FetchReach at 1.00 final-step and lifts the held-out ArmReach:
  # benchmarks/experiments/reach_and_stay.md).
  gamma: 0.9

FetchPush-v4:
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  # The paper code's goal: the whole 25-d state, the commanded goal holding the target at the gripper's
  # and at the block's slots (the block-only goal stays at the zero-action rate:
  # benchmarks/experiments/fetch_push_goals.md). With hold, once the block is at its target the goal commands the
  # gripper where it is: under the paper's goal the gripper pushes the block on (22 of 26 blocks that reached the
  # goal left it, against 5 of 26 with hold, same models and episodes); trained with hold, final-step success 0.10
  # and 0.13 and time at goal 0.09 and 0.11 over the 100k-250k evaluations (seeds 0 and 1), against 0.02-0.04 and 0.04
  # for the paper's goal, any-step 0.13-0.16 against 0.14-0.28 (benchmarks/experiments/push_hold.md). The paper's goal:
  # env_wrapper: sb3_contrastive.envs.state_goals.FetchStateGoal (hold off, the runs before this change).
  env_wrapper:
    - sb3_contrastive.envs.state_goals.FetchStateGoal:
        hold: True
  # A layer norm after every hidden layer of every tower: with the hold goal, seed 0's final-step success over the
  # 275k-425k evaluations is 0.51 against 0.15 without it (the same seed), 0.49 over 750k-1M against 0.17 for the
  # paper's goal without it; seed 1 (level with the hold goal without it over 100k-250k: 0.10 against 0.13) reaches
  # 0.40 over 750k-1M. Final zips at 1M: 0.76 / 0.54 / 0.35 and 0.54 / 0.34 / 0.21 any-step / final-step / time
  # at goal (benchmarks/experiments/push_hold.md). The entry without it: policy_kwargs "dict(layer_norm=False)".
  policy_kwargs: "dict(layer_norm=True)"
  # For a CPU box: 4 envs and 32 updates per 64 env steps (update-to-data ratio 1/2) instead of the paper's 1
  # update per env step: 1/4 (4 or 8 envs) is level per minute and behind per env step, 1/8 (4 or 8 envs) and 8 envs
  # at 1/2 behind on both (benchmarks/experiments/data_axis.md).
  n_envs: 4
  train_freq: 16
  gradient_steps: 32

# Slide and pick-and-place take push's goal choice, the whole state with hold (the block-only goal stays at the
# zero-action rate on push, and hold keeps the blocks that reach the goal there: benchmarks/experiments/
# fetch_push_goals.md, push_hold.md); not measured on these two tasks.
FetchSlide-v4:
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_wrapper:
    - sb3_contrastive.envs.state_goals.FetchStateGoal:
        hold: True

FetchPickAndPlace-v4:
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_wrapper:
    - sb3_contrastive.envs.state_goals.FetchStateGoal:
        hold: True

# Image Fetch (64x64 camera images; the goal is an image of the scene at the goal). Image-task settings
# of Table 2: train-collect interval 64 and a learned entropy coefficient, towards the paper code's target
# entropy of 0 (its config.py; not -dim(a)). Not measured here. These entries keep the paper's NCE, which on the
# image maze's raw images collapses to one logit for every pair: where little of a scene moves, try the maze entries'
# loss='cpc_backward', logsumexp_coef=0.0 and center_images=True (benchmarks/experiments/image_maze.md).
sb3_contrastive/FetchReachImage-v0: &fetch_image
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  train_freq: 64
  gradient_steps: 64
  ent_coef: 'auto'
  target_entropy: 0.0
  # The actor reads the critic's CNN features, detached (as DrQ and SAC-AE), instead of two CNNs of its own (the
  # paper code's actor has its own encoder): about half the FLOPs per update (benchmarks/experiments/image_update_costs.md).
  policy_kwargs: "dict(actor_encoder='critic')"

sb3_contrastive/FetchPushImage-v0:
  <<: *fetch_image

sb3_contrastive/PointReach-v0:
  n_timesteps: !!float 2e4
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  learning_starts: 1000
  batch_size: 128
  # JaxGCRL's recipe, as FetchReach's: it ends at the goal, where the paper's binary NCE reaches the goal and drifts
  # off it (benchmarks/experiments/ladder_reach.md).
  loss: 'cpc'
  logsumexp_coef: 0.1
  ent_coef: 'auto'
  target_entropy: 'auto_0.5'
  random_goal_fraction: 0.0
  policy_kwargs: "dict(net_arch=[64, 64], repr_dim=16, energy='l2', activation_fn=nn.SiLU)"
  # FetchReach's reach horizon (benchmarks/experiments/reach_and_stay.md).
  gamma: 0.9

# A reaching task of our own, held out from the recipe choices: the paper's binary NCE at PointReach's sizes, so that
# the reach-and-stay suite compares the recipes on it from the package defaults (benchmarks/experiments/reach_and_stay.md).
sb3_contrastive/ArmReach-v0:
  n_timesteps: !!float 2e4
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  learning_starts: 1000
  batch_size: 128
  policy_kwargs: "dict(net_arch=[64, 64], repr_dim=16)"

# The point mazes (state: fast checks; image: the paper's point Spiral11x11 task). 100-step episodes.
sb3_contrastive/PointSpiral11x11-v0: &point_maze
  n_timesteps: !!float 2e5
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"

sb3_contrastive/PointNineRooms-v0:
  <<: *point_maze

# Image tasks (Table 2): train-collect interval 64 and a learned entropy coefficient (target 0, as above).
sb3_contrastive/PointSpiral11x11Image-v0: &point_maze_image
  <<: *point_maze
  n_timesteps: !!float 1e6
  train_freq: 64
  gradient_steps: 64
  ent_coef: 'auto'
  target_entropy: 0.0
  # The paper's binary NCE (and CPC with its logsumexp penalty) collapses here: 14 of the image's 4,096 pixels move,
  # and the critic settles at one logit for every pair, log(1 / 255). Backward InfoNCE without the penalty (its free
  # constant is per goal, which the actor's choice of action does not see) on images minus their running mean
  # separates positives (benchmarks/experiments/image_maze.md). The actor reads the critic's CNN features, as above.
  loss: 'cpc_backward'
  logsumexp_coef: 0.0
  policy_kwargs: "dict(actor_encoder='critic', center_images=True)"

sb3_contrastive/PointNineRoomsImage-v0:
  <<: *point_maze_image

# The paper's ant umaze (700-step episodes, success within 0.5 m), with FetchPush's CPU-box envs and
# update-to-data ratio (4 envs, 32 updates per 64 env steps).
sb3_contrastive/AntUMaze-v0:
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  n_envs: 4
  train_freq: 16
  gradient_steps: 32

# The paper's sawyer tasks on Meta-World v3 (150-step episodes, success within 5 cm), CPU-box settings as above.
sb3_contrastive/SawyerPush-v0: &sawyer
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  n_envs: 4
  train_freq: 16
  gradient_steps: 32

sb3_contrastive/SawyerBin-v0:
  <<: *sawyer

# The same tasks with the paper code's 7-d goals (hand, gripper and object; success still reads the object).
sb3_contrastive/SawyerPushStateGoal-v0:
  <<: *sawyer

sb3_contrastive/SawyerBinStateGoal-v0:
  <<: *sawyer

# Appendix F.2: sawyer push with the 7-d goal's first 1-7 entries (benchmarks.suite goal_dimension).
sb3_contrastive/SawyerPushGoalDims1-v0:
  <<: *sawyer

sb3_contrastive/SawyerPushGoalDims2-v0:
  <<: *sawyer

sb3_contrastive/SawyerPushGoalDims3-v0:
  <<: *sawyer

sb3_contrastive/SawyerPushGoalDims4-v0:
  <<: *sawyer

sb3_contrastive/SawyerPushGoalDims5-v0:
  <<: *sawyer

sb3_contrastive/SawyerPushGoalDims6-v0:
  <<: *sawyer

sb3_contrastive/SawyerPushGoalDims7-v0:
  <<: *sawyer

# Image tasks (Table 2): train-collect interval 64 and a learned entropy coefficient (target 0, as above).
sb3_contrastive/SawyerPushImage-v0: &sawyer_image
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  train_freq: 64
  gradient_steps: 64
  ent_coef: 'auto'
  target_entropy: 0.0
  # The actor reads the critic's CNN features, as above.
  policy_kwargs: "dict(actor_encoder='critic')"

sb3_contrastive/SawyerBinImage-v0:
  <<: *sawyer_image
