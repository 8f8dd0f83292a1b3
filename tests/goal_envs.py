"""Small goal-conditioned envs with known dynamics, for the tests."""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class RingEnv(gym.Env):
    """
    A tabular chain of ``n_states`` states on a ring, observed as one-hot vectors. An action ``a > 0``
    moves one state clockwise with probability ``move_prob`` (else stays), ``a <= 0`` counter-clockwise.
    Start state and goal are uniform, unless ``start_probs`` is given. The transition matrices are exposed
    for exact occupancy computations.

    :param move_prob: Probability of moving, one for all states or one per state (a chain whose stationary
        distribution is not uniform)
    :param start_probs: Distribution of the start state (default: uniform)
    """

    def __init__(self, n_states: int = 5, move_prob: float | list[float] = 0.7, start_probs: np.ndarray | None = None):
        self.n_states = n_states
        self.move_prob = np.broadcast_to(np.asarray(move_prob, dtype=float), (n_states,))
        self.start_probs = start_probs
        one_hot = spaces.Box(0.0, 1.0, shape=(n_states,), dtype=np.float32)
        self.observation_space = spaces.Dict({"observation": one_hot, "achieved_goal": one_hot, "desired_goal": one_hot})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._state, self._goal = 0, 0

    def transition_matrix(self, direction: int) -> np.ndarray:
        """:return: ``P[s, s']`` for the actions of sign ``direction``"""
        eye = np.eye(self.n_states)
        return (1 - self.move_prob)[:, None] * eye + self.move_prob[:, None] * np.roll(eye, direction, axis=1)

    def stationary_distribution(self) -> np.ndarray:
        """:return: the state distribution that the uniform random policy leaves unchanged"""
        chain = (self.transition_matrix(+1) + self.transition_matrix(-1)) / 2
        values, vectors = np.linalg.eig(chain.T)
        stationary = np.real(vectors[:, np.argmin(np.abs(values - 1))])
        return stationary / stationary.sum()

    def _obs(self) -> dict[str, np.ndarray]:
        eye = np.eye(self.n_states, dtype=np.float32)
        return {"observation": eye[self._state], "achieved_goal": eye[self._state], "desired_goal": eye[self._goal]}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return (np.argmax(achieved_goal, -1) == np.argmax(desired_goal, -1)).astype(np.float32) - 1.0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if self.start_probs is None:
            self._state, self._goal = self.np_random.integers(self.n_states, size=2)
        else:
            self._state = int(self.np_random.choice(self.n_states, p=self.start_probs))
            self._goal = int(self.np_random.integers(self.n_states))
        return self._obs(), {"is_success": self._state == self._goal}

    def step(self, action: np.ndarray):
        if self.np_random.random() < self.move_prob[self._state]:
            self._state = (self._state + (1 if action[0] > 0 else -1)) % self.n_states
        obs = self._obs()
        return (
            obs,
            float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], None)),
            False,
            False,
            {"is_success": self._state == self._goal},
        )


class ImageRingEnv(RingEnv):
    """
    ``RingEnv`` whose goals are 64x64 RGB images: state ``k`` lights the band of columns ``[12 k, 12 k + 12)``, so an
    image's mean over a band is that state's share of it. The observation stays the one-hot state.
    """

    BAND = 12

    def __init__(self, **kwargs: Any):
        super().__init__(**kwargs)
        assert self.n_states * self.BAND <= 64
        image = spaces.Box(0, 255, shape=(64, 64, 3), dtype=np.uint8)
        self.observation_space = spaces.Dict(
            {"observation": self.observation_space["observation"], "achieved_goal": image, "desired_goal": image}
        )

    def image(self, state: int) -> np.ndarray:
        """:return: The goal image of ``state``"""
        image = np.zeros((64, 64, 3), dtype=np.uint8)
        image[:, self.BAND * state : self.BAND * (state + 1)] = 255
        return image

    def band_means(self, images: np.ndarray) -> np.ndarray:
        """:return: ``(..., n_states)`` each band's mean over ``(..., 64, 64, 3)`` images, in the images' units"""
        bands = images[..., : self.BAND * self.n_states, :].reshape(*images.shape[:-2], self.n_states, self.BAND, 3)
        return bands.mean(axis=(-4, -2, -1))

    def _obs(self) -> dict[str, np.ndarray]:
        obs = super()._obs()
        return {**obs, "achieved_goal": self.image(self._state), "desired_goal": self.image(self._goal)}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return (self.band_means(achieved_goal).argmax(-1) == self.band_means(desired_goal).argmax(-1)).astype(np.float32) - 1


def random_policy_success(env_id: str, n_episodes: int) -> tuple[float, float]:
    """
    :return: Success of uniformly random actions at any step and at the final step, over episodes
        seeded ``0 .. n_episodes - 1`` (actions seeded 0)
    """
    env = gym.make(env_id)
    env.action_space.seed(0)
    any_step, final = [], []
    for episode in range(n_episodes):
        _, info = env.reset(seed=episode)
        reached, done = info["is_success"], False
        while not done:
            _, _, terminated, truncated, info = env.step(env.action_space.sample())
            reached, done = reached or info["is_success"], terminated or truncated
        any_step.append(reached)
        final.append(info["is_success"])
    env.close()
    print(f"{env_id}: random actions succeed at any step {np.mean(any_step):.2f}, at the final step {np.mean(final):.2f}")
    return float(np.mean(any_step)), float(np.mean(final))


def seeded_rollout(env_id: str, seed: int, action_seed: int, n_steps: int, keys: tuple[str, ...]) -> np.ndarray:
    """
    :return: The ``keys`` of every observation of an episode seeded ``seed`` under random actions seeded
        ``action_seed``, one flattened row per step
    """
    env = gym.make(env_id)
    env.action_space.seed(action_seed)
    observations = [env.reset(seed=seed)[0]]
    observations += [env.step(env.action_space.sample())[0] for _ in range(n_steps)]
    env.close()
    return np.stack([np.concatenate([np.ravel(obs[key]) for key in keys]) for obs in observations])


# A ContrastiveRL small enough to train a few steps on any env in a test.
TINY_KWARGS: dict[str, Any] = dict(
    buffer_size=2_000, batch_size=16, train_freq=64, gradient_steps=2, ent_coef="auto",
    policy_kwargs=dict(net_arch=[32], repr_dim=8), device="cpu",
)  # fmt: skip
