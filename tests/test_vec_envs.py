"""The buffer behind SB3's real collection loop with 3 envs whose episodes differ in length and in how they end."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from scipy import stats
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

from sb3_contrastive import ContrastiveRL
from tests.conftest import FAST


class TaggedEnv(gym.Env):
    """
    Observes ``(env uid, episode, step)``. Each step ends the episode (``terminated``) with probability
    ``end_prob``; at ``max_steps`` it is truncated. Records every finished episode's length and how it ended.
    """

    def __init__(self, uid: int, end_prob: float, max_steps: int = 15):
        tag = spaces.Box(-np.inf, np.inf, (3,), np.float32)
        self.observation_space = spaces.Dict({"observation": tag, "achieved_goal": tag, "desired_goal": tag})
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.uid, self.end_prob, self.max_steps = uid, end_prob, max_steps
        self.episode, self.t = -1, 0
        self.finished: list[tuple[int, int, bool]] = []  # (episode, length, terminated)

    def _obs(self) -> dict[str, np.ndarray]:
        tag = np.array([self.uid, self.episode, self.t], np.float32)
        return {"observation": tag, "achieved_goal": tag.copy(), "desired_goal": np.zeros(3, np.float32)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.episode, self.t = self.episode + 1, 0
        return self._obs(), {}

    def step(self, action):
        self.t += 1
        terminated = bool(self.np_random.random() < self.end_prob)
        truncated = not terminated and self.t >= self.max_steps
        if terminated or truncated:
            self.finished.append((self.episode, self.t, terminated))
        return self._obs(), 0.0, terminated, truncated, {}

    def compute_reward(self, achieved_goal, desired_goal, info):
        return np.zeros(np.shape(achieved_goal)[:-1])


def intact_episodes(env: TaggedEnv, rows: int) -> dict[tuple[int, int], int]:
    """:return: ``(uid, episode) -> length`` of the finished episodes that a ring of ``rows`` rows still holds whole"""
    written = sum(length + 1 for _, length, _ in env.finished) + env.t  # the unfinished episode's states too
    start, intact = 0, {}
    for episode, length, _ in env.finished:
        if start >= written - rows:
            intact[(env.uid, episode)] = length
        start += length + 1
    return intact


def test_three_envs_through_sb3s_collection_loop():
    envs = [TaggedEnv(0, end_prob=0.25), TaggedEnv(1, end_prob=0.0), TaggedEnv(2, end_prob=0.1)]
    vec_env = DummyVecEnv([lambda env=env: env for env in envs])
    # 60 rows per env; no gradient step (random actions throughout), only collection.
    settings = {**FAST, "buffer_size": 180, "learning_starts": 10_000}
    model = ContrastiveRL("MultiInputPolicy", vec_env, **settings, gamma=0.7, seed=0)
    model.learn(150)
    buffer = model.replay_buffer
    assert buffer.column_full.any() and not buffer.column_full.all(), "some columns have wrapped and some not"
    ends = {terminated for env in envs for *_, terminated in env.finished}
    assert ends == {True, False}, "episodes end by termination and by truncation"

    intact = {key: length for env in envs for key, length in intact_episodes(env, buffer.buffer_size).items()}
    assert buffer.n_transitions == sum(intact.values())
    overwritten = {(env.uid, episode) for env in envs for episode, *_ in env.finished} - set(intact)
    assert overwritten, "the ring has overwritten an episode"

    np.random.seed(0)
    batch = buffer.sample(100_000)
    start, goal = batch.observations["observation"].numpy().astype(int), batch.goals.numpy().astype(int)
    np.testing.assert_array_equal(start[:, :2], goal[:, :2])
    # Start states: only the transitions of intact episodes (never an overwritten or unfinished one), uniformly.
    transitions = [(uid, episode, t) for (uid, episode), length in intact.items() for t in range(length)]
    index = {transition: i for i, transition in enumerate(transitions)}
    sampled = [index.get(tuple(row)) for row in start]
    assert None not in sampled
    counts = np.bincount(sampled, minlength=len(transitions))
    assert stats.chisquare(counts).pvalue > 1e-3

    # Goals: offset k >= 1 with P(k) proportional to gamma^k, truncated at each episode's terminal state.
    gamma = model.gamma
    horizon = np.array([intact[(uid, episode)] for uid, episode in start[:, :2]]) - start[:, 2]
    offsets = goal[:, 2] - start[:, 2]
    assert (offsets >= 1).all() and (offsets <= horizon).all()
    expected, uniform = np.zeros(16), np.zeros(16)
    for h, n in zip(*np.unique(horizon, return_counts=True), strict=True):
        weights = gamma ** np.arange(1, h + 1)
        expected[1 : h + 1] += n * weights / weights.sum()
        uniform[1 : h + 1] += n / h
    observed = np.bincount(offsets, minlength=16)
    assert stats.chisquare(observed[1:], expected[1:]).pvalue > 1e-3
    assert stats.chisquare(observed[1:], uniform[1:]).pvalue < 1e-12, "the same counts reject uniform future goals"


def test_envs_stepping_while_training_in_this_process_say_that_nothing_overlaps():
    vec_env = DummyVecEnv([lambda uid=uid: TaggedEnv(uid, end_prob=0.1) for uid in range(2)])
    model = ContrastiveRL("MultiInputPolicy", vec_env, **FAST, step_envs_while_training=True, seed=0)
    with pytest.warns(UserWarning, match="overlaps nothing with a DummyVecEnv"):
        model.learn(8)


@pytest.mark.parametrize("vec_env_class", [DummyVecEnv, SubprocVecEnv])
def test_envs_step_while_the_algorithm_trains_and_every_episode_stays_whole(vec_env_class, tmp_path):
    vec_env = vec_env_class([lambda uid=uid: TaggedEnv(uid, end_prob=0.1) for uid in range(2)])
    settings = {**FAST, "learning_starts": 40, "train_freq": 4, "gradient_steps": 1}
    model = ContrastiveRL("MultiInputPolicy", vec_env, **settings, step_envs_while_training=True, seed=0)
    in_flight, train = [], model.train

    def train_and_look(gradient_steps: int, batch_size: int) -> None:
        # A step was sent before this training phase, and (in worker processes) is being stepped during it.
        in_flight.append(model._step_in_flight is not None and getattr(vec_env, "waiting", True))
        train(gradient_steps, batch_size)

    model.train = train_and_look
    model.learn(200, progress_bar=True)
    model.learn(104, reset_num_timesteps=False)
    assert model.num_timesteps == 304 and model._step_in_flight is None
    # Every training phase but each learn's last ran while a step was in flight.
    assert len(in_flight) == (304 - 40) // 8 and sum(in_flight) == len(in_flight) - 2
    np.random.seed(0)
    batch = model.replay_buffer.sample(5_000)
    start, goal = batch.observations["observation"].numpy().astype(int), batch.goals.numpy().astype(int)
    # Each goal a later state of the same env's same episode: no step was lost, doubled or stored in another episode.
    np.testing.assert_array_equal(start[:, :2], goal[:, :2])
    assert (goal[:, 2] > start[:, 2]).all()
    # The option is saved, the env wrapper that sends the steps is not.
    del model.train
    model.save(tmp_path / "model")
    assert ContrastiveRL.load(tmp_path / "model", env=vec_env).step_envs_while_training
    vec_env.close()
