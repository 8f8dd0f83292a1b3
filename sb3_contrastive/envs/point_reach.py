"""A 2-D point that must reach a goal position: the smallest goal-conditioned task, for quick checks."""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class PointReachEnv(gym.Env):
    """
    A point in the square ``[-1, 1]^2`` moves by ``step_size * action`` each step (clipped to the square).
    Start and goal are uniform over the square; success is being within ``distance_threshold`` of the goal.

    :param step_size: Largest move per step along each axis
    :param distance_threshold: Success radius
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012

    def __init__(self, step_size: float = 0.1, distance_threshold: float = 0.1):
        self.step_size = step_size
        self.distance_threshold = distance_threshold
        box = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Dict({"observation": box, "achieved_goal": box, "desired_goal": box})
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._position = np.zeros(2, dtype=np.float32)
        self._goal = np.zeros(2, dtype=np.float32)

    def _obs(self) -> dict[str, np.ndarray]:
        return {
            "observation": self._position.copy(),
            "achieved_goal": self._position.copy(),
            "desired_goal": self._goal.copy(),
        }

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Sparse reward, vectorised over leading axes: 0 within the threshold, -1 elsewhere."""
        distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(distance >= self.distance_threshold).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._position = self.np_random.uniform(-1.0, 1.0, size=2).astype(np.float32)
        self._goal = self.np_random.uniform(-1.0, 1.0, size=2).astype(np.float32)
        return self._obs(), {"is_success": self._success()}

    def _success(self) -> bool:
        return bool(np.linalg.norm(self._position - self._goal) < self.distance_threshold)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        move = self.step_size * np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0)
        self._position = np.clip(self._position + move, -1.0, 1.0).astype(np.float32)
        obs = self._obs()
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], None))
        return obs, reward, False, False, {"is_success": self._success()}
