"""The paper's ant umaze on gymnasium-robotics' AntMaze: success within 0.5, is_success, determinism, a run."""

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env

from sb3_contrastive import ContrastiveRL
from tests.goal_envs import seeded_rollout

ENV_ID = "sb3_contrastive/AntUMaze-v0"


def test_spaces_checkers_and_time_limit():
    env = gym.make(ENV_ID)
    assert env.spec.max_episode_steps == 700
    check_env(env.unwrapped)
    gym_check_env(env.unwrapped, skip_render_check=True)
    obs, info = env.reset(seed=0)
    assert obs["achieved_goal"].shape == obs["desired_goal"].shape == (2,) and "is_success" in info
    np.testing.assert_allclose(obs["achieved_goal"], obs["observation"][:2])


def test_same_seed_same_episode():
    runs = [seeded_rollout(ENV_ID, seed=5, action_seed=3, n_steps=10, keys=("observation", "desired_goal")) for _ in range(2)]
    np.testing.assert_array_equal(runs[0], runs[1])


def test_success_within_half_a_metre_batch_and_single():
    env = gym.make(ENV_ID).unwrapped
    achieved = np.zeros((4, 2))
    desired = np.array([[0.3, 0.0], [0.0, 0.49], [0.51, 0.0], [2.0, 2.0]])
    np.testing.assert_array_equal(env.compute_reward(achieved, desired, None), [0.0, 0.0, -1.0, -1.0])
    assert [env.compute_reward(a, d, None) for a, d in zip(achieved, desired, strict=True)] == [0.0, 0.0, -1.0, -1.0]
    # The step's reward and is_success follow the same rule as compute_reward.
    env.reset(seed=0)
    obs, reward, _, _, info = env.step(np.zeros(8, dtype=np.float32))
    assert reward == env.compute_reward(obs["achieved_goal"], obs["desired_goal"], info) and info["is_success"] == (
        reward == 0.0
    )


def test_contrastive_rl_runs_on_ant_umaze():
    model = ContrastiveRL(
        "MultiInputPolicy", gym.make(ENV_ID), learning_starts=100, buffer_size=2_000, batch_size=16, train_freq=16,
        gradient_steps=1, policy_kwargs=dict(net_arch=[32], repr_dim=8), device="cpu",
    )  # fmt: skip
    model.learn(800)  # the first 700-step episode ends, then it trains
    assert model._n_updates > 0
