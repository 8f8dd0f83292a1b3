"""SB3's SAC and TD3 with HerReplayBuffer on every image env: relabelled image goals get the rewards of their positions."""

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3 import SAC, TD3, HerReplayBuffer

from sb3_contrastive.envs import IMAGE_IDS
from sb3_contrastive.envs.image_layout import channels_last
from sb3_contrastive.envs.mujoco_images import GoalImageRegistry, image_digest, sparse_reward

pytestmark = pytest.mark.slow
STEPS = {"sb3_contrastive/SawyerPushImage-v0": 400, "sb3_contrastive/SawyerBinImage-v0": 400}  # 150-step episodes


class PositionRecorder(gym.Wrapper):
    """Records the position behind every goal image the env returns, from its infos, by the image's digest."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.positions: dict[int, np.ndarray] = {}

    def _record(self, observation: dict, info: dict) -> None:
        for key, which in (("achieved_goal", "achieved_position"), ("desired_goal", "desired_position")):
            self.positions[int(image_digest(observation[key]))] = info[which]

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        self._record(observation, info)
        return observation, info

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        self._record(observation, info)
        return observation, reward, terminated, truncated, info


def true_positions(env: gym.Env, images: np.ndarray) -> np.ndarray:
    """:return: The position behind each image: the maze's geometry, or the positions the MuJoCo scenes reported"""
    images = channels_last(images)
    if hasattr(env.unwrapped, "positions_from_images"):
        return env.unwrapped.positions_from_images(images)
    return np.array([env.positions[int(digest)] for digest in image_digest(images)])


@pytest.mark.parametrize(("env_id", "algorithm"), [(env_id, SAC) for env_id in IMAGE_IDS] + [(IMAGE_IDS[0], TD3)])
def test_her_relabels_image_goals_with_the_rewards_of_their_positions(env_id, algorithm):
    steps = STEPS.get(env_id, 200)
    env = gym.make(env_id)
    env = env if hasattr(env.unwrapped, "positions_from_images") else PositionRecorder(env)
    model = algorithm(
        "MultiInputPolicy",
        env,
        replay_buffer_class=HerReplayBuffer,
        buffer_size=steps,
        learning_starts=steps - 50,
        batch_size=16,
        seed=0,
        device="cpu",
    )
    model.learn(steps)  # SB3's default HER settings: 4 future goals per transition, relabelled through compute_reward
    assert model.num_timesteps == steps and model._n_updates > 0
    batch = model.replay_buffer.sample(64, env=None)
    achieved, desired = batch.next_observations["achieved_goal"].numpy(), batch.observations["desired_goal"].numpy()
    assert achieved.shape[1] == 3, "SB3 hands image goals channels first"
    positions = [true_positions(env, images) for images in (achieved, desired)]
    threshold = env.unwrapped.distance_threshold
    np.testing.assert_array_equal(batch.rewards.numpy().ravel(), sparse_reward(*positions, threshold))
    # Most goals are relabelled (HER's 4 of 5), and some of those are reached: both rewards are checked.
    commanded = {int(d) for d in image_digest(channels_last(model.replay_buffer.observations["desired_goal"][:steps, 0]))}
    assert sum(int(d) not in commanded for d in image_digest(channels_last(desired))) > 32
    assert 0 < (batch.rewards.numpy() == 0).sum() < 64


def test_registry_keeps_the_newest_positions():
    registry = GoalImageRegistry(capacity=2)
    for digest, position in ((1, [0.0]), (2, [1.0]), (1, [2.0]), (3, [3.0])):
        registry.add(digest, np.array(position))
    # 1 was re-added after 2, so 2 is the oldest and goes; 1 keeps its newest position.
    assert len(registry) == 2 and registry.get(2) is None and registry.get(1) == (2.0,) and registry.get(3) == (3.0,)
