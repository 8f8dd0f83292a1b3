# Goal-conditioned behaviour cloning (sb3_contrastive.GCBC, the paper's GCBC baseline), in rl-baselines3-zoo format:
#   python -m sb3_contrastive.zoo train --algo gcbc --env FetchPush-v4 -conf zoo_hyperparams/gcbc.yml
# Each entry takes the data settings of ContrastiveRL's entry for the task (zoo_hyperparams/contrastive_rl.yml): its
# envs, goals, discount of the relabelled goals, batches, updates and actor network, so that the two agents differ
# in their objective only. GCBC's own defaults are the paper's: each transition's own future goal, no entropy term.

FetchReach-v4:
  n_timesteps: !!float 3e4
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  learning_starts: 1000
  gamma: 0.9
  policy_kwargs: "dict(activation_fn=nn.SiLU)"

sb3_contrastive/PointReach-v0:
  n_timesteps: !!float 2e4
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  learning_starts: 1000
  batch_size: 128
  gamma: 0.9
  policy_kwargs: "dict(net_arch=[64, 64], activation_fn=nn.SiLU)"

FetchPush-v4:
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  env_wrapper: sb3_contrastive.envs.state_goals.FetchStateGoal
  n_envs: 4
  train_freq: 16
  gradient_steps: 32

sb3_contrastive/SawyerPush-v0: &four_envs
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  n_envs: 4
  train_freq: 16
  gradient_steps: 32

sb3_contrastive/SawyerBin-v0:
  <<: *four_envs

sb3_contrastive/AntUMaze-v0:
  <<: *four_envs
