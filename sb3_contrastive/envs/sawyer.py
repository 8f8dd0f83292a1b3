"""The paper's sawyer tasks on Meta-World v3 (sawyer push, sawyer bin), with state or image observations."""

from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from sb3_contrastive.envs.mujoco_images import OffscreenCamera, goal_info, preserved_state, reward_from_info, sparse_reward

# Per task: the Meta-World v3 env, the point the state's hand xyz reads (the paper's code, its env_utils.py:
# the fingertips' midpoint for push, which reaches the puck's height; the hand body, 4.5 cm above it, for bin),
# and the free camera of the images (in front of the table, looking back at the robot and down at 45 degrees,
# framed on the object's and the goals' region).
TASKS: dict[str, dict[str, Any]] = {
    "push": {
        "env_name": "push-v3",
        "hand": "fingertips",
        "camera": {"lookat": (0.0, 0.7, 0.08), "distance": 0.65, "azimuth": -90.0, "elevation": -45.0},
    },
    "bin": {
        "env_name": "bin-picking-v3",
        "hand": "body",
        "camera": {"lookat": (0.0, 0.7, 0.05), "distance": 0.75, "azimuth": -90.0, "elevation": -45.0},
    },
}
# The paper's push goals (x, y ranges); z is the puck's resting height. Meta-World, like the paper's code,
# redraws a goal closer than PUSH_MIN_DISTANCE to the puck (in xy).
PUSH_GOAL_LOW, PUSH_GOAL_HIGH = np.array([-0.1, 0.5]), np.array([0.1, 0.9])
PUSH_MIN_DISTANCE = 0.15
OBJECT_QPOS = slice(9, 12)  # the object's free joint position in Meta-World's qpos (hand joints first)
# goal="state" (the paper's code, its env_utils.py): the goal is the state's hand xyz, gripper opening and
# object xyz; the commanded goal puts the hand at the target (for bin 3 cm above it) with this gripper opening.
STATE_GOAL_DIM = 7
STATE_GOAL_OBJECT = slice(4, 7)
COMMANDED_HAND_OFFSET = {"push": np.zeros(3), "bin": np.array([0.0, 0.0, 0.03])}
COMMANDED_GRIPPER = {"push": 0.5, "bin": 0.4}
GOALS = ("object", "state")
# bin_goals="air" (the paper's code): the target bin's centre jittered by up to 5 cm on each axis, a uniform
# point of the segment to it from the cube's start, at a height drawn uniformly in [0.03, 0.12] m.
AIR_GOAL_JITTER, AIR_GOAL_HEIGHT = 0.05, (0.03, 0.12)


class SawyerGoalEnv(gym.Env):
    """
    A Sawyer arm of Meta-World v3 with the paper's goals: ``task="push"`` pushes a puck to a goal drawn in
    x in [-0.1, 0.1], y in [0.5, 0.9] (``push-v3``, redrawn closer than 0.15 m to the puck, as Meta-World
    does); ``task="bin"`` carries a cube towards the other bin, to a goal at a uniform point of the segment
    from the cube's start to its resting place at the target bin's centre (``bin-picking-v3``). Object
    starts are Meta-World's ranges; every draw comes from ``self.np_random``, so that ``reset(seed=...)``
    repeats an episode. The episode goes on after success (the time limit of 150 steps ends it).

    State version: ``observation`` = hand xyz (push: the fingertips' midpoint; bin: the hand body), gripper
    opening (0 closed, 1 open), object xyz, object quaternion (wxyz), 11 values; ``achieved_goal`` = object
    xyz; ``desired_goal`` = goal xyz. With ``goal="state"`` (the paper's code) both goals are 7-d instead,
    the first 7 entries of the state: the
    achieved goal is the hand, the gripper and the object, and the commanded goal puts the hand at the
    goal (3 cm above it for bin), the gripper at 0.5 (push) or 0.4 (bin), and the object at the goal;
    ``compute_reward`` then compares the object entries (4:7). Positions
    come from the simulator: the object's body position, and, for the goals, the object's settled start
    (its height for push, one end of the segment for bin) and the target bin's body. Success is an
    object within ``distance_threshold`` of the goal (5 cm), reported as ``info["is_success"]``.

    With ``image=True`` all three keys are ``image_size x image_size x 3`` uint8 renderings of a fixed
    camera: ``observation`` and ``achieved_goal`` the current scene, ``desired_goal`` the scene at reset
    with the object placed at the goal (the simulator's state is restored exactly afterwards). Sites are
    not drawn, so Meta-World's goal marker never gives the goal away. A 3-D render does not give the
    object's position back, so ``compute_reward`` reads it from ``info["achieved_position"]`` and
    ``info["desired_position"]`` (every step's info has them). ``info`` also holds a checksum of both
    images: a relabelled image goal (HER's) is scored by the position registered when an env of this process
    returned that image (``mujoco_images.RENDERED_GOALS``), and an image of neither raises.

    :param task: ``"push"`` (sawyer push) or ``"bin"`` (sawyer bin)
    :param image: Whether observations and goals are images instead of states
    :param goal: ``"object"`` (the object's xyz) or ``"state"`` (the paper's 7-d hand, gripper and object);
        state observations only
    :param goal_dims: With ``goal="state"``, None (the paper's code: the 7-d goal, success on the object alone) or the
        goal's first ``goal_dims`` entries, 1 to 7 (appendix F.2's sweep: 1 is the hand's x, 4 the hand and the gripper),
        reached when the whole goal vector is within ``distance_threshold``
    :param bin_goals: Bin goals ``"table"`` (on the segment, at the cube's resting height) or ``"air"`` (the
        paper's code: the segment's end jittered by 5 cm, the height uniform in [0.03, 0.12] m, so the cube must
        be lifted)
    :param image_size: Side of the images, in pixels
    :param distance_threshold: Success radius, in metres (5 cm in the paper)
    :param render_mode: ``"rgb_array"`` (the camera of the images) or None
    :param hold: With ``goal="state"`` (the whole 7-d goal): once the object is within ``distance_threshold`` of the
        goal, command the hand and the gripper where they are, so that staying there reaches the goal (off: the
        paper's, the hand commanded onto the target); ``FetchStateGoal``'s ``hold`` on Fetch
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 80}  # noqa: RUF012

    def __init__(
        self,
        task: str = "push",
        image: bool = False,
        goal: str = "object",
        goal_dims: int | None = None,
        bin_goals: str = "table",
        image_size: int = 64,
        distance_threshold: float = 0.05,
        render_mode: str | None = None,
        hold: bool = False,
    ):
        if task not in TASKS:
            raise ValueError(f"Unknown task {task!r}: expected one of {sorted(TASKS)}.")
        if goal not in GOALS or (image and goal != "object"):
            raise ValueError(f"Unknown goal {goal!r}: expected one of {GOALS} ('object' only with image=True).")
        if goal_dims is not None and (goal != "state" or not 1 <= goal_dims <= STATE_GOAL_DIM):
            raise ValueError(
                f"goal_dims cuts goal='state' to its first 1 to {STATE_GOAL_DIM} entries, got {goal_dims} with goal={goal!r}."
            )
        if hold and (goal != "state" or goal_dims is not None):
            raise ValueError(
                "hold=True commands the hand where it is once the object is at the goal: it needs goal='state' with the "
                f"whole 7-d goal, not goal={goal!r} with goal_dims={goal_dims}."
            )
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS  # imported here: it registers its own envs

        self.task = task
        self.image = image
        if bin_goals not in ("table", "air"):
            raise ValueError(f"Unknown bin_goals {bin_goals!r}: expected 'table' or 'air'.")
        self.goal = goal
        self.goal_dims = goal_dims
        self.hold = hold
        # The goal entries that decide success (GoalDistanceInfo measures the distance over them).
        self.success_slot = STATE_GOAL_OBJECT if goal == "state" and goal_dims is None else slice(None)
        self.bin_goals = bin_goals
        self.image_size = image_size
        self.distance_threshold = distance_threshold
        self.render_mode = render_mode
        self.sawyer = ALL_V3_ENVIRONMENTS[TASKS[task]["env_name"]]()
        self.model, self.data = self.sawyer.model, self.sawyer.data
        reset_space = self.sawyer._random_reset_space  # object xyz, then Meta-World's goal xyz
        self._object_low, self._object_high = reset_space.low[:2].copy(), reset_space.high[:2].copy()
        self._goal_site = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, "goal")  # -1 in the bin task
        if image:
            goal_space = spaces.Box(0, 255, shape=(image_size, image_size, 3), dtype=np.uint8)
            observation_space = goal_space
        else:
            goal_dim = (goal_dims or STATE_GOAL_DIM) if goal == "state" else 3
            goal_space = spaces.Box(-np.inf, np.inf, shape=(goal_dim,), dtype=np.float64)
            observation_space = spaces.Box(-np.inf, np.inf, shape=(11,), dtype=np.float64)
        self.observation_space = spaces.Dict(
            {"observation": observation_space, "achieved_goal": goal_space, "desired_goal": goal_space}
        )
        self.action_space = spaces.Box(-1.0, 1.0, shape=(4,), dtype=np.float32)  # hand dx, dy, dz; gripper
        self._camera = OffscreenCamera(self.model, image_size, TASKS[task]["camera"])  # hides the sites
        self._goal = np.zeros(3)
        self._goal_image = np.zeros((image_size, image_size, 3), dtype=np.uint8)

    def render_scene(self) -> np.ndarray:
        """
        :return: The camera's image of the current scene, ``image_size x image_size x 3`` uint8
        """
        return self._camera.render(self.data)

    def _render_goal(self) -> np.ndarray:
        """
        The scene with the object at the goal (positions only: all that rendering needs); the simulator's
        state is restored exactly afterwards, warm start included (``preserved_state``).
        """
        with preserved_state(self.model, self.data):
            self.data.qpos[OBJECT_QPOS] = self._goal
            mujoco.mj_fwdPosition(self.model, self.data)
            return self.render_scene()

    def object_position(self) -> np.ndarray:
        """
        :return: The object's xyz, as the simulator has it
        """
        return self.data.body("obj").xpos.copy()

    def _state(self) -> np.ndarray:
        hand = self.sawyer.tcp_center if TASKS[self.task]["hand"] == "fingertips" else self.data.body("hand").xpos
        gripper = np.linalg.norm(self.data.body("rightclaw").xpos - self.data.body("leftclaw").xpos)
        gripper = np.clip(gripper / 0.1, 0.0, 1.0)  # Meta-World's normalisation: the fingers open ~0.1 m
        return np.concatenate([hand, [gripper], self.object_position(), self.data.body("obj").xquat])

    def _obs(self) -> dict[str, np.ndarray]:
        if self.image:
            current = self.render_scene()
            return {"observation": current, "achieved_goal": current.copy(), "desired_goal": self._goal_image.copy()}
        if self.goal == "state":
            state = self._state()
            commanded = [self._goal + COMMANDED_HAND_OFFSET[self.task], [COMMANDED_GRIPPER[self.task]], self._goal]
            if self.hold and np.linalg.norm(state[STATE_GOAL_OBJECT] - self._goal) < self.distance_threshold:
                commanded[:2] = [state[:3], state[3:4]]  # the hand and the gripper where they are
            size = self.goal_dims or STATE_GOAL_DIM
            return {"observation": state, "achieved_goal": state[:size], "desired_goal": np.concatenate(commanded)[:size]}
        return {"observation": self._state(), "achieved_goal": self.object_position(), "desired_goal": self._goal.copy()}

    def _info(self, obs: dict[str, np.ndarray]) -> dict[str, Any]:
        position = self.object_position()
        if self.goal_dims is not None:  # the whole cut goal: compute_reward's rule
            success = bool(self.compute_reward(obs["achieved_goal"], obs["desired_goal"], None) == 0.0)
        else:
            success = bool(np.linalg.norm(position - self._goal) < self.distance_threshold)
        if self.image:
            return {"is_success": success, **goal_info(obs["achieved_goal"], obs["desired_goal"], position, self._goal)}
        return {"is_success": success, "achieved_position": position, "desired_position": self._goal.copy()}

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """
        Sparse reward, vectorised over leading axes: 0 within the threshold, -1 elsewhere (float64). The
        image versions take the positions from ``info`` (one dict, or an array or sequence of them, one per
        image), or for relabelled image goals from the positions registered with the images (``reward_from_info``).
        """
        if self.image:
            return reward_from_info(achieved_goal, desired_goal, info, self.distance_threshold)
        if self.goal == "state":
            achieved_goal, desired_goal = (np.asarray(g)[..., self.success_slot] for g in (achieved_goal, desired_goal))
        return sparse_reward(achieved_goal, desired_goal, self.distance_threshold)

    def _place_object(self, xy: np.ndarray) -> None:
        qpos, qvel = self.data.qpos.copy(), self.data.qvel.copy()
        qpos[OBJECT_QPOS] = [xy[0], xy[1], self.model.qpos0[OBJECT_QPOS][2]]
        qvel[9:15] = 0.0
        self.sawyer.set_state(qpos, qvel)

    def _sample_goal(self, start: np.ndarray) -> np.ndarray:
        if self.task == "push":
            while True:
                xy = self.np_random.uniform(PUSH_GOAL_LOW, PUSH_GOAL_HIGH)
                if np.linalg.norm(xy - start[:2]) >= PUSH_MIN_DISTANCE:
                    return np.array([xy[0], xy[1], start[2]])
        if self.bin_goals == "air":
            target = self.data.body("bin_goal").xpos + self.np_random.uniform(-AIR_GOAL_JITTER, AIR_GOAL_JITTER, 3)
            goal = start + self.np_random.uniform() * (target - start)
            goal[2] = self.np_random.uniform(*AIR_GOAL_HEIGHT)
            return goal
        target = np.array([*self.data.body("bin_goal").xpos[:2], start[2]])  # both bins' floors are level
        return start + self.np_random.uniform() * (target - start)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict]:
        """
        :param seed: Seed of the object's start and the goal
        :param options: ``{"object": xy, "goal": xyz}`` to place them by hand (each optional)
        """
        super().reset(seed=seed)
        options = options or {}
        mujoco.mj_resetData(self.model, self.data)
        object_xy = self.np_random.uniform(self._object_low, self._object_high)
        self._place_object(np.asarray(options.get("object", object_xy), dtype=np.float64))
        self.sawyer._reset_hand()  # 50 steps to Meta-World's start of the hand; the object settles meanwhile
        mujoco.mj_forward(self.model, self.data)  # positions of the settled state
        start = self.object_position()
        goal = self._sample_goal(start)
        self._goal = np.asarray(options.get("goal", goal), dtype=np.float64).copy()
        self.sawyer._target_pos = self._goal.copy()
        if self._goal_site >= 0:  # keep Meta-World's (hidden) marker at the goal
            self.model.site_pos[self._goal_site] = self._goal
            mujoco.mj_forward(self.model, self.data)
        if self.image:
            self._goal_image = self._render_goal()  # rendered once per episode
        obs = self._obs()
        return obs, self._info(obs)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict]:
        action = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self.sawyer.set_xyz_action(action[:3])  # moves the mocap body the hand is welded to
        self.sawyer.do_simulation([action[3], -action[3]], n_frames=self.sawyer.frame_skip)
        mujoco.mj_forward(self.model, self.data)  # positions of the new state, as Meta-World's step does
        obs = self._obs()
        info = self._info(obs)
        return obs, float(info["is_success"]) - 1.0, False, False, info

    def render(self) -> np.ndarray | None:
        return self.render_scene() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        self._camera.close()
        self.sawyer.close()
