"""ContrastiveRL solves a small goal-reaching task of our own, quickly."""

import numpy as np
from stable_baselines3.common.env_util import make_vec_env

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.evaluation import evaluate_success
from tests.conftest import make_point_env


def test_solves_point_reach():
    env = make_vec_env(make_point_env, n_envs=1, seed=0)
    model = ContrastiveRL(
        "MultiInputPolicy",
        env,
        learning_starts=1_000,
        batch_size=128,
        policy_kwargs=dict(net_arch=[64, 64], repr_dim=16),
        seed=0,
        device="cpu",
    )
    random_policy = evaluate_success(model, make_point_env(), n_eval_episodes=50, deterministic=False)
    model.learn(6_000)
    trained = evaluate_success(model, make_point_env(), n_eval_episodes=50)
    assert random_policy["success_any"] < 0.2
    assert trained["success_any"] >= 0.9, trained
    assert np.isfinite(trained["mean_reward"])
