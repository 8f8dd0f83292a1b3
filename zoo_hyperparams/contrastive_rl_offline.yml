# Offline ContrastiveRL (paper Fig. 1 / Table 1), in rl-baselines3-zoo format:
#   python -m sb3_contrastive.zoo train_offline --env AntMaze_UMaze-v4 -conf zoo_hyperparams/contrastive_rl_offline.yml
# n_timesteps counts gradient steps. Table 3 changes from the online defaults: batch 1024, repr_dim 16,
# hidden (1024, 1024), future goals for the actor (random_goal_fraction 0); the reference code adds twin
# critics and a behaviour-cloning term with coefficient 0.05.
# `dataset` is the default dataset: a Minari id looked up locally under MINARI_DATASETS_PATH (nothing is
# downloaded; fetch it once with `minari download D4RL/antmaze/umaze-v1` where the hub is reachable) or
# a .npz file of sb3_contrastive.common.datasets.save_episodes_npz. Override it with --dataset, e.g.
# --dataset D4RL/antmaze/umaze-diverse-v1 or D4RL/antmaze/medium-play-v1 on the matching env.
# The D4RL AntMaze datasets in Minari were recorded on gymnasium-robotics' AntMaze v4 envs (27-d
# observation); load_dataset checks every key and shape against the env and says what differs.

AntMaze_UMaze-v4: &antmaze
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  dataset: 'D4RL/antmaze/umaze-v1'
  monitor_kwargs: "dict(info_keywords=('success',))"
  batch_size: 1024
  buffer_size: 2000000
  random_goal_fraction: 0.0
  bc_coef: 0.05
  # AntMaze keeps the ant's xy out of 'observation' (it is the achieved goal): phi(s, a) needs both.
  policy_kwargs: "dict(net_arch=[1024, 1024], repr_dim=16, n_critics=2, state_keys=('observation', 'achieved_goal'))"

AntMaze_Medium_Diverse_GR-v4:
  <<: *antmaze
  dataset: 'D4RL/antmaze/medium-diverse-v1'

AntMaze_Large_Diverse_GR-v4:
  <<: *antmaze
  dataset: 'D4RL/antmaze/large-diverse-v1'

# The package's own task, for a quick start from a dataset you write (no default dataset):
#   python -m sb3_contrastive.zoo train_offline --env sb3_contrastive/PointReach-v0 \
#       -conf zoo_hyperparams/contrastive_rl_offline.yml --dataset pointreach_random.npz
sb3_contrastive/PointReach-v0:
  n_timesteps: !!float 2e4
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  batch_size: 1024
  random_goal_fraction: 0.0
  bc_coef: 0.05
  policy_kwargs: "dict(net_arch=[1024, 1024], repr_dim=16, n_critics=2)"
