# sb3-contrib's TQC + HerReplayBuffer as rl-baselines3-zoo ships it for the Fetch tasks (hyperparams/tqc.yml:
# FetchPush-v1, FetchSlide-v1 and FetchPickAndPlace-v1), unchanged but for monitor_kwargs (the monitor records
# is_success), under gymnasium-robotics' -v4 ids (rl-zoo has no -v4 entries: its default entry, without HER, would
# be used). One env, one update of batch 2048 per env step, three layers of 512: 40.5 GFLOP an update (torch
# FlopCounterMode), 0.78 s at one CPU thread, so 250k env steps take 54 hours on a CPU. For a GPU:
#   python -m sb3_contrastive.zoo train --algo tqc --env FetchPush-v4 -conf benchmarks/baselines/tqc_her.yml --device cuda
# No VecNormalize, as rl-zoo's entry. tqc_her_cpu.yml is the same agent scaled down for a CPU.

FetchPush-v4: &fetch
  n_timesteps: !!float 1e6
  policy: 'MultiInputPolicy'
  monitor_kwargs: "dict(info_keywords=('is_success',))"
  buffer_size: 1000000
  batch_size: 2048
  gamma: 0.95
  learning_rate: !!float 1e-3
  tau: 0.05
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs: "dict(goal_selection_strategy='future', n_sampled_goal=4)"
  policy_kwargs: "dict(net_arch=[512, 512, 512], n_critics=2)"

FetchSlide-v4:
  <<: *fetch
  n_timesteps: !!float 3e6

FetchPickAndPlace-v4:
  <<: *fetch
