# SB3 TD3 + HerReplayBuffer, the benchmarks' second baseline, in rl-baselines3-zoo format:
#   python -m sb3_contrastive.zoo train --algo td3 --env FetchReach-v4 -conf benchmarks/baselines/td3_her.yml
# The settings of sac_her.yml (rl_zoo3's tuned SAC FetchReach entry: batch 256, gamma 0.95,
# lr 1e-3, [64, 64], 4 future goals per transition, VecNormalize),
# with VecNormalize on observations and goals only (not rewards).
# The paper's longer tasks (mazes, push, sawyer, ant) keep that and take gamma 0.99, lr 3e-4 and the
# networks of ContrastiveRL's Table 2 ([256, 256]).

FetchReach-v4: &fetch
  n_timesteps: !!float 2e4
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  buffer_size: 1000000
  # rl_zoo3's TD3 exploration: Gaussian action noise of std 0.1.
  noise_type: 'normal'
  noise_std: 0.1
  batch_size: 256
  gamma: 0.95
  learning_rate: !!float 1e-3
  learning_starts: 1000
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[64, 64])"
  # Observations and goals only, as OpenAI's HER baselines and SB3's maintainers normalise them for off-policy HER
  # agents (hill-a/stable-baselines#198, DLR-RM/stable-baselines3#819): VecNormalize's default also scales rewards,
  # which turns HER's relabelled 0/-1 rewards into a moving target.
  normalize: "dict(norm_obs=True, norm_reward=False)"

sb3_contrastive/PointReach-v0:
  <<: *fetch

sb3_contrastive/ArmReach-v0:
  <<: *fetch

sb3_contrastive/PointSpiral11x11-v0: &long
  <<: *fetch
  n_timesteps: !!float 1e6
  gamma: 0.99
  learning_rate: !!float 3e-4
  policy_kwargs: "dict(net_arch=[256, 256])"

FetchPush-v4: &push
  <<: *long
  # The envs and update-to-data ratio of ContrastiveRL's entry: 4 envs, 32 updates per 64 env steps.
  n_envs: 4
  train_freq: 16
  gradient_steps: 32
sb3_contrastive/PointNineRooms-v0:
  <<: *long
sb3_contrastive/AntUMaze-v0:
  <<: *push
  # 700-step episodes over 4 envs: HER samples only once an episode has ended (Table 2's 10,000 random steps).
  learning_starts: 10000
sb3_contrastive/SawyerPush-v0:
  <<: *push
sb3_contrastive/SawyerBin-v0:
  <<: *push
sb3_contrastive/SawyerPushStateGoal-v0:
  <<: *push
sb3_contrastive/SawyerBinStateGoal-v0:
  <<: *push
