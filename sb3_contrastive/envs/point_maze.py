"""2-D point mazes of the paper's image tasks (point Spiral11x11, point NineRooms), with state or image observations."""

from collections import deque
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_contrastive.envs.image_layout import channels_last

# "#" is a wall cell, "." a free cell. Our own layouts: one corridor spiralling to the centre, and a
# 3 x 3 grid of 3 x 3 rooms joined by one-cell doorways.
MAZES = {
    "spiral11x11": (
        "...........",
        "##########.",
        ".........#.",
        ".#######.#.",
        ".#.....#.#.",
        ".#.###.#.#.",
        ".#.#...#.#.",
        ".#.#####.#.",
        ".#.......#.",
        ".#########.",
        "...........",
    ),
    "nine_rooms": (
        "...#...#...",
        ".......#...",
        "...#.......",
        "#.###.###.#",
        "...#...#...",
        ".......#...",
        "...#.......",
        "#.###.###.#",
        "...#...#...",
        ".......#...",
        "...#.......",
    ),
}
FLOOR, WALL, AGENT = np.array([235, 235, 235], np.uint8), np.array([60, 60, 60], np.uint8), np.array([30, 90, 220], np.uint8)


class PointMazeEnv(gym.Env):
    """
    A point in a grid maze. Positions are in cell units (cell ``(i, j)`` spans ``[i, i + 1) x [j, j + 1)``);
    an action in ``[-1, 1]^2`` moves the point by ``action`` cells, in ``n_substeps`` sub-moves, each axis
    separately, so that the point slides along walls and never crosses them. Start and goal are uniform
    over the free cells; success is a goal within ``distance_threshold`` (Euclidean, in cells).

    With ``image=True`` the observation and both goals are ``image_size x image_size x 3`` uint8 top-down
    renderings: the goal image is the maze with the point at the goal position. ``compute_reward`` then
    locates the point in the images (the centroid of its pixels).

    :param maze: A name of ``MAZES`` or a layout (rows of ``#`` and ``.``)
    :param image: Whether observations and goals are images instead of xy positions
    :param image_size: Side of the images, in pixels
    :param distance_threshold: Success radius in cells (2 in the paper)
    :param n_substeps: Collision checks per step
    :param render_mode: ``"rgb_array"`` or None
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 10}  # noqa: RUF012

    def __init__(
        self,
        maze: str | tuple[str, ...] = "spiral11x11",
        image: bool = False,
        image_size: int = 64,
        distance_threshold: float = 2.0,
        n_substeps: int = 10,
        render_mode: str | None = None,
    ):
        layout = MAZES[maze] if isinstance(maze, str) else maze
        self.walls = np.array([[cell == "#" for cell in row] for row in layout], dtype=bool)
        self.height, self.width = self.walls.shape
        self.free_cells = np.argwhere(~self.walls)
        self.image = image
        self.image_size = image_size
        self.distance_threshold = distance_threshold
        self.n_substeps = n_substeps
        self.render_mode = render_mode
        if image:
            goal_space = spaces.Box(0, 255, shape=(image_size, image_size, 3), dtype=np.uint8)
        else:
            goal_space = spaces.Box(0.0, float(max(self.height, self.width)), shape=(2,), dtype=np.float32)
        self.observation_space = spaces.Dict(
            {"observation": goal_space, "achieved_goal": goal_space, "desired_goal": goal_space}
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        # Pixel centres in cell units, and the floor plan, for rendering.
        self._pixel_rows = (np.arange(image_size) + 0.5) * self.height / image_size
        self._pixel_cols = (np.arange(image_size) + 0.5) * self.width / image_size
        wall_pixels = self.walls[self._pixel_rows.astype(int)][:, self._pixel_cols.astype(int)]
        self._background = np.where(wall_pixels[..., None], WALL, FLOOR)
        self._agent_radius = 0.35
        self._position = np.zeros(2, dtype=np.float32)
        self._goal = np.zeros(2, dtype=np.float32)
        self._goal_obs = self._as_goal(self._goal)

    def _is_free(self, position: np.ndarray) -> bool:
        row, col = int(position[0]), int(position[1])
        return 0 <= position[0] < self.height and 0 <= position[1] < self.width and not self.walls[row, col]

    def _sample_position(self) -> np.ndarray:
        cell = self.free_cells[self.np_random.integers(len(self.free_cells))]
        return (cell + self.np_random.uniform(0.0, 1.0, size=2)).astype(np.float32)

    def render_position(self, position: np.ndarray) -> np.ndarray:
        """
        :param position: xy position in cells
        :return: The top-down image with the point there
        """
        image = self._background.copy()
        disc = (self._pixel_rows[:, None] - position[0]) ** 2 + (self._pixel_cols[None, :] - position[1]) ** 2
        image[disc <= self._agent_radius**2] = AGENT
        return image

    def positions_from_images(self, images: np.ndarray) -> np.ndarray:
        """
        :param images: Images of ``render_position``, with any leading axes
        :return: The point's position in each (centroid of its pixels), shape ``(..., 2)``
        """
        mask = np.all(images == AGENT, axis=-1)
        count = np.maximum(mask.sum(axis=(-2, -1)), 1)
        rows = (mask * self._pixel_rows[:, None]).sum(axis=(-2, -1)) / count
        cols = (mask * self._pixel_cols[None, :]).sum(axis=(-2, -1)) / count
        return np.stack([rows, cols], axis=-1)

    def _as_goal(self, position: np.ndarray) -> np.ndarray:
        return self.render_position(position) if self.image else position.copy()

    def _obs(self) -> dict[str, np.ndarray]:
        current = self._as_goal(self._position)
        return {"observation": current, "achieved_goal": current.copy(), "desired_goal": self._goal_obs.copy()}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """Sparse reward, vectorised over leading axes: 0 within the threshold, -1 elsewhere."""
        return -(self._distance(np.asarray(achieved_goal), np.asarray(desired_goal)) >= self.distance_threshold).astype(
            np.float32
        )

    def _distance(self, achieved_goal: np.ndarray, desired_goal: np.ndarray) -> np.ndarray:
        if self.image:  # goals in either channel order (SB3's buffers hold images channels first)
            achieved_goal, desired_goal = (self.positions_from_images(channels_last(g)) for g in (achieved_goal, desired_goal))
        return np.linalg.norm(achieved_goal - desired_goal, axis=-1)

    def shortest_path_length(self, start: np.ndarray, goal: np.ndarray) -> int:
        """
        :param start: xy position in cells
        :param goal: xy position in cells
        :return: Number of cell-to-cell moves (4-connected) between their cells
        """
        target = (int(goal[0]), int(goal[1]))
        distances = {(int(start[0]), int(start[1])): 0}
        queue = deque(distances)
        while queue:
            cell = queue.popleft()
            if cell == target:
                return distances[cell]
            for step in ((1, 0), (-1, 0), (0, 1), (0, -1)):
                nxt = (cell[0] + step[0], cell[1] + step[1])
                if 0 <= nxt[0] < self.height and 0 <= nxt[1] < self.width and not self.walls[nxt] and nxt not in distances:
                    distances[nxt] = distances[cell] + 1
                    queue.append(nxt)
        raise ValueError(f"No path from {start} to {goal}.")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict]:
        """
        :param seed: Seed of the start and goal sampling
        :param options: ``{"start": xy, "goal": xy}`` to place them by hand (each optional)
        """
        super().reset(seed=seed)
        options = options or {}
        self._position = np.asarray(options.get("start", self._sample_position()), dtype=np.float32)
        self._goal = np.asarray(options.get("goal", self._sample_position()), dtype=np.float32)
        self._goal_obs = self._as_goal(self._goal)  # rendered once per episode
        return self._obs(), {"is_success": self._success()}

    def _success(self) -> bool:
        return bool(np.linalg.norm(self._position - self._goal) < self.distance_threshold)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        move = np.clip(np.asarray(action, dtype=np.float32), -1.0, 1.0) / self.n_substeps
        position = self._position.copy()
        for _ in range(self.n_substeps):
            for axis in (0, 1):
                trial = position.copy()
                trial[axis] += move[axis]
                if self._is_free(trial):
                    position = trial
        self._position = position
        obs = self._obs()
        success = self._success()
        return obs, float(success) - 1.0, False, False, {"is_success": success}

    def render(self) -> np.ndarray | None:
        return self.render_position(self._position) if self.render_mode == "rgb_array" else None
