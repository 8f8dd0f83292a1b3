"""Small goal-conditioned envs with known dynamics, for the tests."""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class RingEnv(gym.Env):
    """
    A tabular chain of ``n_states`` states on a ring, observed as one-hot vectors. An action ``a > 0``
    moves one state clockwise with probability ``move_prob`` (else stays), ``a <= 0`` counter-clockwise.
    Start state and goal are uniform. The transition matrices are exposed for exact occupancy computations.
    """

    def __init__(self, n_states: int = 5, move_prob: float = 0.7):
        self.n_states = n_states
        self.move_prob = move_prob
        one_hot = spaces.Box(0.0, 1.0, shape=(n_states,), dtype=np.float32)
        self.observation_space = spaces.Dict({"observation": one_hot, "achieved_goal": one_hot, "desired_goal": one_hot})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        self._state, self._goal = 0, 0

    def transition_matrix(self, direction: int) -> np.ndarray:
        """:return: ``P[s, s']`` for the actions of sign ``direction``"""
        eye = np.eye(self.n_states)
        return (1 - self.move_prob) * eye + self.move_prob * np.roll(eye, direction, axis=1)

    def _obs(self) -> dict[str, np.ndarray]:
        eye = np.eye(self.n_states, dtype=np.float32)
        return {"observation": eye[self._state], "achieved_goal": eye[self._state], "desired_goal": eye[self._goal]}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        return (np.argmax(achieved_goal, -1) == np.argmax(desired_goal, -1)).astype(np.float32) - 1.0

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self._state, self._goal = self.np_random.integers(self.n_states, size=2)
        return self._obs(), {"is_success": self._state == self._goal}

    def step(self, action: np.ndarray):
        if self.np_random.random() < self.move_prob:
            self._state = (self._state + (1 if action[0] > 0 else -1)) % self.n_states
        obs = self._obs()
        return obs, float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], None)), False, False, {
            "is_success": self._state == self._goal
        }
