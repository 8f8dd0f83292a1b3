"""A planar two-link arm whose fingertip must reach a goal and stay there: joint torques, so stopping takes braking."""

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces


class ArmReachEnv(gym.Env):
    """
    A two-link arm in the plane, its base at the origin, links of ``link_lengths``. Actions in ``[-1, 1]^2`` are
    joint accelerations (``max_acceleration`` rad/s^2 at 1) against a viscous ``damping``, integrated over
    ``substeps`` Euler steps of ``dt`` seconds, so the arm keeps moving unless the policy brakes: reaching a goal
    and staying there are two skills. Joint speeds are clipped to ``max_speed``.

    ``observation``: the joints' cos and sin, their speeds, and the fingertip's xy (8-d). ``achieved_goal``: the
    fingertip's xy; ``desired_goal``: the fingertip's xy at joint angles drawn uniformly (so every goal is
    reachable). The start angles are uniform, at rest. Success: the fingertip within ``distance_threshold`` of
    the goal.

    :param link_lengths: Lengths of the two links (m)
    :param max_acceleration: Joint acceleration at action 1 (rad/s^2)
    :param damping: Viscous damping of the joint speeds (1/s)
    :param max_speed: Largest joint speed (rad/s)
    :param dt: Integration step (s)
    :param substeps: Integration steps per env step
    :param distance_threshold: Success radius (m)
    """

    metadata: dict[str, Any] = {"render_modes": []}  # noqa: RUF012
    # The joint speeds' entries of ``observation``: zero at rest (``sb3_contrastive.envs.state_goals.AtRestGoal``).
    velocity_indices = (4, 5)

    def __init__(
        self,
        link_lengths: tuple[float, float] = (0.5, 0.4),
        max_acceleration: float = 8.0,
        damping: float = 2.0,
        max_speed: float = 3.0,
        dt: float = 0.05,
        substeps: int = 2,
        distance_threshold: float = 0.05,
    ):
        self.link_lengths = np.asarray(link_lengths, dtype=np.float64)
        self.max_acceleration = max_acceleration
        self.damping = damping
        self.max_speed = max_speed
        self.dt = dt
        self.substeps = substeps
        self.distance_threshold = distance_threshold
        reach = float(self.link_lengths.sum())
        goal_box = spaces.Box(-reach, reach, shape=(2,), dtype=np.float32)
        high = np.array([1.0] * 4 + [max_speed] * 2 + [reach] * 2, dtype=np.float32)
        self.observation_space = spaces.Dict(
            {"observation": spaces.Box(-high, high, dtype=np.float32), "achieved_goal": goal_box, "desired_goal": goal_box}
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._angles = np.zeros(2)
        self._speeds = np.zeros(2)
        self._goal = np.zeros(2, dtype=np.float32)

    def fingertip(self, angles: np.ndarray) -> np.ndarray:
        """
        :param angles: ``(..., 2)`` joint angles: the first link's from the x axis, the second's from the first link
        :return: ``(..., 2)`` the fingertip's xy
        """
        angles = np.asarray(angles)
        first, both = angles[..., 0], angles[..., 0] + angles[..., 1]
        x = self.link_lengths[0] * np.cos(first) + self.link_lengths[1] * np.cos(both)
        y = self.link_lengths[0] * np.sin(first) + self.link_lengths[1] * np.sin(both)
        return np.stack([x, y], axis=-1)

    def _obs(self) -> dict[str, np.ndarray]:
        tip = self.fingertip(self._angles).astype(np.float32)
        observation = np.concatenate([np.cos(self._angles), np.sin(self._angles), self._speeds, tip]).astype(np.float32)
        return {"observation": observation, "achieved_goal": tip.copy(), "desired_goal": self._goal.copy()}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Sparse reward, vectorised over leading axes: 0 within the threshold, -1 elsewhere."""
        distance = np.linalg.norm(np.asarray(achieved_goal) - np.asarray(desired_goal), axis=-1)
        return -(distance >= self.distance_threshold).astype(np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self._angles = self.np_random.uniform(-np.pi, np.pi, size=2)
        self._speeds = np.zeros(2)
        self._goal = self.fingertip(self.np_random.uniform(-np.pi, np.pi, size=2)).astype(np.float32)
        obs = self._obs()
        return obs, {"is_success": self._success(obs)}

    def _success(self, obs: dict[str, np.ndarray]) -> bool:
        return bool(np.linalg.norm(obs["achieved_goal"] - obs["desired_goal"]) < self.distance_threshold)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        acceleration = self.max_acceleration * np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        for _ in range(self.substeps):
            self._speeds = np.clip(
                self._speeds + self.dt * (acceleration - self.damping * self._speeds), -self.max_speed, self.max_speed
            )
            self._angles = (self._angles + self.dt * self._speeds + np.pi) % (2 * np.pi) - np.pi
        obs = self._obs()
        reward = float(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], None))
        return obs, reward, False, False, {"is_success": self._success(obs)}
