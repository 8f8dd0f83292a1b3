# ContrastiveRL hyperparameters, in rl-baselines3-zoo format.
# Defaults of the algorithm are the paper's Table 2 (batch 256, lr 3e-4, gamma 0.99, buffer 1e6,
# train-collect interval 16 with 16 gradient steps, repr_dim 64, hidden (256, 256), actor min std 1e-6,
# no entropy term for state-based tasks, random goals for the actor). Entries only list what differs.

FetchReach-v4:
  n_timesteps: !!float 3e4
  policy: 'MultiInputPolicy'
  # 10,000 random steps (Table 2) would spend a third of this budget on a task that random
  # exploration already covers: the arm learns from its first episodes.
  learning_starts: 1000
