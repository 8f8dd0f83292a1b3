"""ContrastiveRL on the real gymnasium-robotics FetchReach-v4 (MuJoCo), briefly."""

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.evaluation import evaluate_success
from tests.conftest import FAST

gym.register_envs(gymnasium_robotics)


@pytest.mark.slow
def test_fetch_reach_end_to_end(tmp_path):
    env = make_vec_env("FetchReach-v4", n_envs=2)
    model = ContrastiveRL("MultiInputPolicy", env, **FAST).learn(400)
    buffer = model.replay_buffer
    assert buffer.observations["observation"].shape[1:] == (2, 10) and buffer.observations["observation"].dtype == np.float32
    # Two 50-step episodes per env: 51 rows each, the terminal state included.
    assert buffer.n_transitions == 400 and buffer.size() == 400 + 8
    model.save(tmp_path / "fetch")
    result = evaluate_success(ContrastiveRL.load(tmp_path / "fetch"), gym.make("FetchReach-v4"), n_eval_episodes=2)
    assert set(result) == {"success_any", "success_final", "mean_reward"} and 0.0 <= result["success_any"] <= 1.0
