"""ContrastiveRL learns a small goal-reaching task of our own, quickly."""

import gymnasium as gym
import pytest
from stable_baselines3.common.env_util import make_vec_env

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.evaluation import evaluate_success
from sb3_contrastive.crl.losses import CRITIC_LOSSES

pytestmark = pytest.mark.slow

ENV_ID = "sb3_contrastive/PointReach-v0"
# Env steps per objective: ~1,500 past where seed 0's success, evaluated every 512 steps, stays at 0.82 or more
# from (cpc_backward 1.5k, cpc_symmetric 2k, nce+c_learning 3k, nce 3.5k); C-learning reaches 0.72 only at 5k and
# forward CPC 0.62 at 5.6k, so they keep 6k. TD InfoNCE at gamma 0.9 (seed 0, every 1,000 steps): 0.56 at 4k, 0.74
# at 5k, 0.80 at 6k, 0.96 at 8k; at 0.99 it is still at 0.14 at 6k (0.82 at 10k). The model-based baseline, whose
# density of a 2-d goal is easy to fit (the paper's point): 0.82 at 2k, 0.98 at 3k, 1.00 at 4k with 5 components; at
# the default 10 the ladder's PointReach rung (its own settings, 3 seeds) reaches 0.9 final-step at 2k, 2k and 5k.
STEPS = {
    "nce": 5_000, "cpc": 6_000, "cpc_backward": 3_000, "cpc_symmetric": 3_500, "nce+c_learning": 4_500, "c_learning": 6_000,
    "td_infonce": 6_500, "model_based": 3_500,
}  # fmt: skip
# The objectives that propagate values by TD alone.
TD_ONLY = ("c_learning", "td_infonce")


def seeded_env(seed: int) -> gym.Env:
    """:return: the task with its episodes seeded (an unseeded one drew other goals each run: a flaky check)"""
    env = gym.make(ENV_ID)
    env.reset(seed=seed)
    return env


@pytest.mark.parametrize("loss", CRITIC_LOSSES)
def test_learns_point_reach(loss):
    model = ContrastiveRL(
        "MultiInputPolicy",
        make_vec_env(ENV_ID, n_envs=1, seed=0),
        loss=loss,
        # C-learning alone propagates values by TD only: at gamma 0.99 it needs ~15k steps here (0.70 then),
        # at 0.9 it is as fast as the others; TD InfoNCE likewise (STEPS).
        gamma=0.9 if loss in TD_ONLY else 0.99,
        learning_starts=1_000,
        batch_size=128,
        ent_coef="auto",
        # The density of vector goals sizes its own output: repr_dim is not its option.
        policy_kwargs=dict(net_arch=[64, 64], **({} if loss == "model_based" else {"repr_dim": 16})),
        seed=0,
        device="cpu",
    )
    random_policy = evaluate_success(model, seeded_env(100), n_eval_episodes=50, deterministic=False)
    model.learn(STEPS[loss])
    trained = evaluate_success(model, seeded_env(200), n_eval_episodes=50)
    # 60-120 episodes take the policy from ~10 % (random) to 75-95 % of goals reached within 0.1 (seed 0);
    # forward CPC plateaus lower on this task (0.52-0.64 from 6k to 9k steps, with 1 or 2 threads).
    assert random_policy["success_any"] < 0.2
    assert trained["success_any"] >= (0.4 if loss == "cpc" else 0.7), trained
