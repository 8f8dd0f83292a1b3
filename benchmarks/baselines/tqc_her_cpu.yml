# tqc_her.yml (rl-baselines3-zoo's TQC + HER Fetch entries) scaled down to the learning compute of ContrastiveRL's
# FetchPush entry on a 2-core CPU: ~10 ms of gradient steps per env step at one torch thread. Measured per update
# (`python -m benchmarks.speed --her-costs`, benchmarks/experiments/speed.md; one thread, AMD EPYC, nothing else
# running): rl-zoo's batch 2048 x [512, 512, 512], 40.5 GFLOP, 829 ms; batch 512 x [256, 256, 256], 2.65 GFLOP,
# 85 ms; batch 256 x [256, 256, 256], 1.33 GFLOP, 47 ms; batch 256 x [256, 256], 0.72 GFLOP, 35 ms (ContrastiveRL's
# entry: 0.67 GFLOP, 20 ms).
# Scaled: the width (512 -> 256, 4x fewer FLOP per sample) and the batch (2048 -> 512), keeping rl-zoo's three
# layers and its large batch, the first lever for HER on few workers (DLR-RM/stable-baselines3#318); one update
# per 8 env steps (rl-zoo: 1) over ContrastiveRL's 4 envs, 16 steps each per rollout (85 ms / 8 = 10.6 ms per env
# step). Everything else is rl-zoo's: gamma 0.95, lr 1e-3, tau 0.05, 2 critics, HER future 4, no VecNormalize.
#   python -m sb3_contrastive.zoo train --algo tqc --env FetchPush-v4 -conf benchmarks/baselines/tqc_her_cpu.yml

FetchPush-v4: &fetch
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  buffer_size: 1000000
  batch_size: 512
  gamma: 0.95
  learning_rate: !!float 1e-3
  tau: 0.05
  # HER samples goals of ended episodes only: one 50-step episode of each of the 4 envs, and 5 more.
  learning_starts: 1000
  n_envs: 4
  train_freq: 16
  gradient_steps: 8
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[256, 256, 256], n_critics=2)"

FetchSlide-v4:
  <<: *fetch
  n_timesteps: !!float 3e6

FetchPickAndPlace-v4:
  <<: *fetch

# The sawyer push task of the paper, 150-step episodes: HER samples once each of the 4 envs has ended one.
sb3_contrastive/SawyerPushStateGoal-v0:
  <<: *fetch
  learning_starts: 1200
