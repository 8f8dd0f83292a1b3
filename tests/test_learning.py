"""ContrastiveRL learns a small goal-reaching task of our own, quickly."""

import gymnasium as gym
from stable_baselines3.common.env_util import make_vec_env

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.evaluation import evaluate_success

ENV_ID = "sb3_contrastive/PointReach-v0"


def test_learns_point_reach():
    model = ContrastiveRL(
        "MultiInputPolicy",
        make_vec_env(ENV_ID, n_envs=1, seed=0),
        learning_starts=1_000,
        batch_size=128,
        ent_coef="auto",
        policy_kwargs=dict(net_arch=[64, 64], repr_dim=16),
        seed=0,
        device="cpu",
    )
    random_policy = evaluate_success(model, gym.make(ENV_ID), n_eval_episodes=50, deterministic=False)
    model.learn(6_000)
    trained = evaluate_success(model, gym.make(ENV_ID), n_eval_episodes=50)
    # 120 episodes take the policy from ~10 % (random) to ~90 % of goals reached within 0.1.
    assert random_policy["success_any"] < 0.2
    assert trained["success_any"] >= 0.8, trained
