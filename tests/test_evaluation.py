"""Evaluation metrics: success at any and at the final step, time at goal and the final distance to the goal."""

import gymnasium as gym
import gymnasium_robotics
import numpy as np
import pytest
from gymnasium.wrappers import TimeLimit
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_contrastive.common.evaluation import GoalDistanceInfo, evaluate_success
from sb3_contrastive.envs import PointReachEnv
from sb3_contrastive.envs.state_goals import FETCH_OBJECT, FetchStateGoal

gym.register_envs(gymnasium_robotics)
EPISODE = 25


class Recorder(gym.Wrapper):
    """Logs, per episode, each step's success and the distance of its goals, computed here on its own."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.episodes: list[list[tuple[bool, float]]] = []

    def reset(self, **kwargs):
        self.episodes.append([])
        return self.env.reset(**kwargs)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        distance = float(np.linalg.norm(observation["achieved_goal"] - observation["desired_goal"]))
        self.episodes[-1].append((bool(info["is_success"]), distance))
        return observation, reward, terminated, truncated, info


class Scripted:
    """Moves at full speed towards the goal; with ``leave``, steps off it again whenever it is there."""

    def __init__(self, leave: bool):
        self.leave = leave

    def predict(self, observation, state=None, episode_start=None, deterministic=True):
        gap = observation["desired_goal"] - observation["achieved_goal"]
        action = np.clip(gap / 0.1, -1.0, 1.0)
        if self.leave:
            at_goal = np.linalg.norm(gap, axis=-1, keepdims=True) < 0.1
            action = np.where(at_goal, 1.0, action)
        return action.astype(np.float32), None


@pytest.mark.parametrize("leave", [False, True])
def test_time_at_goal_and_final_distance_match_the_episodes(leave):
    recorder = Recorder(TimeLimit(PointReachEnv(), EPISODE))
    env = DummyVecEnv([lambda: GoalDistanceInfo(recorder)])
    env.seed(0)
    metrics = evaluate_success(Scripted(leave), env, n_eval_episodes=20)
    episodes = [episode for episode in recorder.episodes if len(episode) == EPISODE][:20]
    assert len(episodes) == 20
    assert metrics["success_any"] == np.mean([any(s for s, _ in episode) for episode in episodes])
    assert metrics["success_final"] == np.mean([episode[-1][0] for episode in episodes])
    assert metrics["time_at_goal"] == pytest.approx(np.mean([np.mean([s for s, _ in episode]) for episode in episodes]))
    assert metrics["final_distance"] == pytest.approx(np.mean([episode[-1][1] for episode in episodes]), rel=1e-6)
    # Both reach the goal in every episode; the one that stays spends most of the episode there and ends on it.
    assert metrics["success_any"] == 1.0
    if leave:
        assert metrics["time_at_goal"] < 0.5 and metrics["final_distance"] > 0.05
    else:
        assert metrics["success_final"] == 1.0 and metrics["time_at_goal"] > 0.5 and metrics["final_distance"] < 0.1


def test_goal_distance_is_the_blocks_on_a_whole_state_goal():
    env = GoalDistanceInfo(FetchStateGoal(gym.make("FetchPush-v4")))
    env.reset(seed=0)
    observation, _, _, _, info = env.step(env.action_space.sample())
    block, target = observation["achieved_goal"][FETCH_OBJECT], observation["desired_goal"][FETCH_OBJECT]
    assert info["goal_distance"] == pytest.approx(float(np.linalg.norm(block - target)))
    # Not the distance of the whole 25-d goal, whose other entries are the gripper, velocities and zeros.
    assert info["goal_distance"] < np.linalg.norm(observation["achieved_goal"] - observation["desired_goal"]) - 0.01
