"""The paper's ant umaze: gymnasium-robotics' AntMaze UMaze with success within 0.5 and SB3's ``is_success``."""

from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium_robotics.envs.maze.ant_maze_v5 import AntMazeEnv
from gymnasium_robotics.envs.maze.maps import U_MAZE


class AntUMazeEnv(AntMazeEnv):
    """
    ``AntMaze_UMaze-v5`` with start and goal cells drawn at random, the full state as observation (the
    ant's xy, which AntMaze keeps out of ``observation``, then the rest), goal = the ant's xy, and success
    within ``distance_threshold`` (0.5, as in the paper and prior work; gymnasium-robotics uses 0.45),
    reported as ``info["is_success"]``. The sparse reward is 0 within the threshold and -1 elsewhere;
    the episode goes on after success (the time limit of 700 steps ends it).

    :param distance_threshold: Success radius, in metres
    :param kwargs: Keyword arguments of gymnasium-robotics' ``AntMazeEnv`` (``render_mode``, ...)
    """

    def __init__(self, distance_threshold: float = 0.5, **kwargs: Any):
        kwargs.setdefault("maze_map", U_MAZE)
        super().__init__(continuing_task=True, **kwargs)
        self.distance_threshold = distance_threshold
        base = self.observation_space["observation"]
        self.observation_space = spaces.Dict(
            {**self.observation_space.spaces, "observation": spaces.Box(-np.inf, np.inf, (base.shape[0] + 2,), base.dtype)}
        )

    def _get_obs(self, ant_obs: np.ndarray) -> dict[str, np.ndarray]:
        obs = super()._get_obs(ant_obs)
        return {**obs, "observation": np.concatenate([obs["achieved_goal"], obs["observation"]])}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Sparse reward, vectorised over leading axes: 0 within the threshold, -1 elsewhere."""
        distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return (distance < self.distance_threshold).astype(np.float64) - 1.0

    def _success(self, obs: dict[str, np.ndarray]) -> bool:
        return bool(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]) < self.distance_threshold)

    def reset(self, *, seed: int | None = None, **kwargs: Any) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        obs, info = super().reset(seed=seed, **kwargs)
        return obs, {**info, "is_success": self._success(obs)}

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        obs, reward, terminated, truncated, info = super().step(action)
        return obs, float(reward), terminated, truncated, {**info, "is_success": self._success(obs)}
