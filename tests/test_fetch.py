"""ContrastiveRL on the real gymnasium-robotics FetchReach-v4 (MuJoCo), briefly."""

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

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

    def evaluation(agent: ContrastiveRL) -> dict[str, float]:
        env = DummyVecEnv([lambda: Monitor(gym.make("FetchReach-v4"))])
        env.seed(0)
        return evaluate_success(agent, env, n_eval_episodes=4)

    result = evaluation(ContrastiveRL.load(tmp_path / "fetch"))
    assert result == evaluation(model), "the zip acts as the model did, on the same episodes"
    # Fetch rewards are 0 on success and -1 elsewhere: episodes that never succeed score -50.
    assert (result["success_any"] == 0.0) == (result["mean_reward"] == -50.0)
