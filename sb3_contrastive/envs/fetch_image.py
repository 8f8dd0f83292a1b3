"""
Image versions of gymnasium-robotics' ``FetchReach-v4`` and ``FetchPush-v4``, with the perturbation
variants of the paper's appendix F.5 (object colour, table colour, initial arm position).
"""

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces
from gymnasium_robotics.envs.fetch.push import MujocoFetchPushEnv
from gymnasium_robotics.envs.fetch.reach import MujocoFetchReachEnv

from sb3_contrastive.envs import mujoco_images
from sb3_contrastive.envs.mujoco_images import OffscreenCamera, goal_info, preserved_state, reward_from_info

# A free MuJoCo camera (mjvCamera) in front of the table and to the right of the arm, at table height:
# it sees the arm, the table and the whole goal workspace (every goal and object position of both
# tasks lies in the frame). The original contrastive RL code looked at the table straight from the
# front (azimuth 180) or from the side (azimuth 90); from straight in front the gripper hides the block
# whenever the block is right behind it (9 % of FetchPush starts), from this oblique view 2 % of starts.
DEFAULT_CAMERA: dict[str, Any] = {"lookat": (1.3, 0.75, 0.45), "distance": 0.9, "azimuth": 145.0, "elevation": -20.0}


def towards_camera(distance: float, camera: dict[str, Any] | None = None) -> tuple[float, float, float]:
    """
    :param distance: Length of the offset, in metres
    :param camera: A camera as ``DEFAULT_CAMERA`` (the default)
    :return: The horizontal xyz offset of that length pointing from the camera's look-at point to the camera
    """
    azimuth = np.radians((camera or DEFAULT_CAMERA)["azimuth"])
    return (round(-distance * np.cos(azimuth), 4), round(-distance * np.sin(azimuth), 4), 0.0)


# Named variants (appendix F.5 of the paper: "Object color changed from black to red; Table color
# changed from white to yellow; Initial arm position moved towards the camera"). gymnasium-robotics'
# scene already has the paper's colours: a dark grey (0.2, 0.2, 0.2) block and a white (0.93) table.
# The arm variant moves the initial gripper 10 cm (horizontally) towards the default camera.
PERTURBATIONS: dict[str, dict[str, Any]] = {
    "original": {},
    "object_color": {"object_rgba": (0.8, 0.1, 0.1, 1.0)},
    "table_color": {"table_rgba": (0.93, 0.8, 0.1, 1.0)},
    "arm_position": {"initial_arm_offset": towards_camera(0.1)},
}

TASKS = {"reach": MujocoFetchReachEnv, "push": MujocoFetchPushEnv}
GRIPPER_ROTATION = np.array([1.0, 0.0, 1.0, 0.0])  # the fixed end-effector orientation of the Fetch tasks
AWAY = np.array([3.0, 3.0, 0.025, 1.0, 0.0, 0.0, 0.0])  # where the block waits, on the floor, while the arm moves


class FetchImageEnv(gym.Env):
    """
    gymnasium-robotics' ``FetchReach-v4`` (``task="reach"``) or ``FetchPush-v4`` (``task="push"``), seen
    through a fixed camera: ``observation`` and ``achieved_goal`` are the current ``image_size x
    image_size x 3`` uint8 image, ``desired_goal`` an image of the same scene placed at the goal. The
    dynamics, start states, goals, actions and success rule (gripper, or block, within 5 cm of the goal)
    are gymnasium-robotics' own: the env holds one of its envs and steps it.

    The goal image: after the inner reset has drawn the start and the goal, the scene is placed at the
    goal and rendered, then the MuJoCo state is restored exactly (``mjSTATE_INTEGRATION``: time, qpos,
    qvel, act, warm start, mocap, controls and applied forces; ``mujoco_images.preserved_state``), so
    the episode starts from the inner reset's state. For reach the gripper is moved to the goal (through
    the mocap weld, as the arm moves, until it is within 1 cm or blocked by the table); for push the
    block is put at the goal and the gripper 6 cm behind it, on the robot's side (the original code also
    moved the hand to the block). The goal marker (target sphere), every other site and the mocap's helper
    geoms are hidden, so only the goal image tells where the goal is. Images have no shadows or reflections.

    ``compute_reward(achieved, desired, info)`` cannot read 3-D positions from a single image: it uses
    ``info["achieved_position"]`` and ``info["desired_position"]`` (gripper or block xyz, goal xyz), which
    every ``info`` holds, and is vectorised over ``info`` given as one dict or a sequence / array of dicts:
    0 within ``distance_threshold``, -1 elsewhere. ``info`` also holds a checksum of both images: a
    relabelled image goal (HER's) is scored by the position registered when an env of this process returned
    that image (``mujoco_images.RENDERED_GOALS``), and an image of neither raises.

    Perturbations (the paper's appendix F.5), all defaulting to the original scene: ``perturbation`` names
    an entry of ``PERTURBATIONS``; ``object_rgba`` and ``table_rgba`` recolour the block and the table;
    ``initial_arm_offset`` moves the initial gripper by an xyz offset (the arm is driven there through the
    mocap and starts at rest; for push the block is kept out of the way meanwhile, and redrawn by
    gymnasium-robotics' rule if it lies within 10 cm of the moved gripper). Goals are still drawn around
    the original initial gripper position. Explicit keyword arguments override those of ``perturbation``.

    :param task: ``"reach"`` or ``"push"``
    :param image_size: Side of the images, in pixels
    :param camera: A free camera as ``DEFAULT_CAMERA`` (``lookat``, ``distance``, ``azimuth``, ``elevation``)
    :param perturbation: A name of ``PERTURBATIONS``
    :param object_rgba: Colour of the block (push only), RGB or RGBA in [0, 1]
    :param table_rgba: Colour of the table, RGB or RGBA in [0, 1]
    :param initial_arm_offset: Offset of the initial gripper position, xyz in metres
    :param render_mode: ``"rgb_array"`` (``render()`` returns the current image) or None
    :param kwargs: Keyword arguments of the gymnasium-robotics env (``reward_type`` is ignored)
    """

    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 25}  # noqa: RUF012

    def __init__(
        self,
        task: str = "push",
        image_size: int = 64,
        camera: dict[str, Any] | None = None,
        perturbation: str = "original",
        object_rgba: Sequence[float] | None = None,
        table_rgba: Sequence[float] | None = None,
        initial_arm_offset: Sequence[float] | None = None,
        render_mode: str | None = None,
        **kwargs: Any,
    ):
        if task not in TASKS:
            raise ValueError(f"Unknown task {task!r}, expected one of {sorted(TASKS)}")
        if perturbation not in PERTURBATIONS:
            raise ValueError(f"Unknown perturbation {perturbation!r}, expected one of {sorted(PERTURBATIONS)}")
        explicit = {"object_rgba": object_rgba, "table_rgba": table_rgba, "initial_arm_offset": initial_arm_offset}
        settings = {**PERTURBATIONS[perturbation], **{key: value for key, value in explicit.items() if value is not None}}
        if task == "reach" and settings.get("object_rgba") is not None:
            raise ValueError("FetchReach has no object: object_rgba only applies to task='push'")
        self.task = task
        self.image_size = image_size
        self.camera_config = dict(camera or DEFAULT_CAMERA)
        self.perturbation = perturbation
        self.object_rgba = _rgba(settings.get("object_rgba"))
        self.table_rgba = _rgba(settings.get("table_rgba"))
        offset = settings.get("initial_arm_offset")
        self.initial_arm_offset = None if offset is None else np.asarray(offset, dtype=np.float64).reshape(3)
        self.render_mode = render_mode

        kwargs.pop("reward_type", None)
        self.fetch = TASKS[task](**kwargs)
        self.model, self.data = self.fetch.model, self.fetch.data
        self.distance_threshold = float(self.fetch.distance_threshold)
        self._setup_scene()

        image = spaces.Box(0, 255, (image_size, image_size, 3), np.uint8)
        self.observation_space = spaces.Dict({"observation": image, "achieved_goal": image, "desired_goal": image})
        self.action_space = self.fetch.action_space
        self._goal_image = np.zeros(image.shape, np.uint8)
        self._image = np.zeros(image.shape, np.uint8)
        self._camera = OffscreenCamera(self.model, image_size, self.camera_config)  # hides the sites (the goal marker)

    # Scene
    # ----------------------------

    def _setup_scene(self) -> None:
        model = self.model
        # Hide the mocap's helper geoms (the camera hides the sites: the goal marker, the block's site).
        mocap_body = model.body("robot0:mocap").id
        model.geom_rgba[model.geom_bodyid == mocap_body, 3] = 0.0
        if self.table_rgba is not None:
            for geom in np.flatnonzero(model.geom_bodyid == model.body("table0").id):
                self._recolour(int(geom), self.table_rgba)
        if self.object_rgba is not None:
            self._recolour(model.geom("object0").id, self.object_rgba)

        self._grip_site = model.site("robot0:grip").id
        self._gripper_body = model.body("robot0:gripper_link").id
        if self.task == "push":
            joint = model.joint("object0:joint")
            self._object_qpos = slice(int(joint.qposadr[0]), int(joint.qposadr[0]) + 7)
            self._object_qvel = slice(int(joint.dofadr[0]), int(joint.dofadr[0]) + 6)
            self._object_site = model.site("object0").id

    def _recolour(self, geom: int, rgba: np.ndarray) -> None:
        """Colour a geom: its material's colour if it has one (the geom's own rgba only counts when set)."""
        material = self.model.geom_matid[geom]
        if material >= 0:
            self.model.mat_rgba[material] = rgba
        self.model.geom_rgba[geom] = rgba

    def render_image(self) -> np.ndarray:
        """:return: The current scene through the camera, ``image_size x image_size x 3`` uint8"""
        return self._camera.render(self.data)

    def gripper_position(self) -> np.ndarray:
        """:return: xyz of the gripper (the grip site)"""
        return self.data.site_xpos[self._grip_site].copy()

    def object_position(self) -> np.ndarray:
        """:return: xyz of the block (push only)"""
        return self.data.site_xpos[self._object_site].copy()

    def achieved_position(self) -> np.ndarray:
        """:return: What the goal is about: the gripper's xyz for reach, the block's for push"""
        return self.gripper_position() if self.task == "reach" else self.object_position()

    @property
    def goal_position(self) -> np.ndarray:
        """The goal's xyz, drawn by gymnasium-robotics at reset."""
        return self.fetch.goal.copy()

    def get_state(self) -> np.ndarray:
        """:return: The MuJoCo integration state (``mjSTATE_INTEGRATION``), a copy"""
        return mujoco_images.get_state(self.model, self.data)

    def set_state(self, state: np.ndarray) -> None:
        """
        :param state: A state of ``get_state``, set exactly, warm start included; derived quantities
            (positions, contacts) are recomputed (``mujoco_images.set_state``)
        """
        mujoco_images.set_state(self.model, self.data, state)

    def move_gripper(self, target: np.ndarray, tolerance: float = 0.01, max_steps: int = 50) -> None:
        """
        Drive the gripper to ``target`` through the mocap weld, one env step (``n_substeps`` MuJoCo steps)
        at a time, until it is within ``tolerance`` or after ``max_steps`` steps (a goal in the table is
        out of reach). The gripper stays blocked as in the task.

        :param target: xyz of the grip site
        :param tolerance: Distance at which to stop, in metres
        :param max_steps: At most this many env steps
        """
        body_to_site = self.data.site_xpos[self._grip_site] - self.data.xpos[self._gripper_body]
        self.data.mocap_pos[0] = np.asarray(target) - body_to_site
        self.data.mocap_quat[0] = GRIPPER_ROTATION
        for _ in range(max_steps):
            mujoco.mj_step(self.model, self.data, nstep=self.fetch.n_substeps)
            self.fetch._step_callback()
            if np.linalg.norm(self.gripper_position() - target) < tolerance:
                break

    def _set_object_qpos(self, qpos: np.ndarray) -> None:
        self.data.qpos[self._object_qpos] = qpos
        self.data.qvel[self._object_qvel] = 0.0

    def _apply_arm_offset(self) -> None:
        """Move the initial gripper by ``initial_arm_offset``; it starts at rest, the block untouched."""
        start_time = self.data.time
        target = self.fetch.initial_gripper_xpos + self.initial_arm_offset
        if self.task == "push":
            block = self.data.qpos[self._object_qpos].copy()
            self._set_object_qpos(AWAY)
        self.move_gripper(target, tolerance=0.002, max_steps=100)
        self.data.qvel[:] = 0.0
        self.data.time = start_time
        if self.task == "push":
            # gymnasium-robotics' rule (at least 10 cm from the initial gripper), from the moved one as well.
            initial, moved = self.fetch.initial_gripper_xpos[:2], self.gripper_position()[:2]
            xy = block[:2]
            while np.linalg.norm(xy - initial) < 0.1 or np.linalg.norm(xy - moved) < 0.1:
                xy = initial + self.fetch.np_random.uniform(-self.fetch.obj_range, self.fetch.obj_range, size=2)
            block[:2] = xy
            self._set_object_qpos(block)
        mujoco.mj_forward(self.model, self.data)

    def render_goal(self) -> np.ndarray:
        """
        :return: The image of the scene placed at the current goal; the MuJoCo state is left unchanged
        """
        goal = self.goal_position
        with preserved_state(self.model, self.data):
            if self.task == "reach":
                self.move_gripper(goal)
            else:
                self._set_object_qpos(AWAY)
                self.move_gripper(np.array([goal[0] - 0.06, goal[1], self.fetch.initial_gripper_xpos[2]]))
                self._set_object_qpos(np.concatenate([goal[:2], [self.fetch.height_offset], AWAY[3:]]))
                mujoco.mj_forward(self.model, self.data)
            return self.render_image()

    # Env
    # ----------------------------

    def _get_obs(self) -> dict[str, np.ndarray]:
        self._image = self.render_image()
        return {"observation": self._image, "achieved_goal": self._image.copy(), "desired_goal": self._goal_image.copy()}

    def _get_info(self, obs: dict[str, np.ndarray]) -> dict[str, Any]:
        achieved, desired = self.achieved_position(), self.goal_position
        success = bool(self.fetch._is_success(achieved, desired))
        return {"is_success": success, **goal_info(obs["achieved_goal"], obs["desired_goal"], achieved, desired)}

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[dict[str, np.ndarray], dict]:
        super().reset(seed=seed)
        self.fetch.reset(seed=seed)
        if self.initial_arm_offset is not None:
            self._apply_arm_offset()
        self._goal_image = self.render_goal()
        obs = self._get_obs()
        return obs, self._get_info(obs)

    def step(self, action: np.ndarray) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        self.fetch.step(action)
        obs = self._get_obs()
        info = self._get_info(obs)
        return obs, float(info["is_success"]) - 1.0, False, False, info

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """
        Sparse reward from the positions behind the images (``reward_from_info``): 0 within
        ``distance_threshold``, -1 elsewhere (float64). Relabelled goals (HER's) are scored by the positions
        registered when the envs of this process returned those images.

        :param achieved_goal: Images, ``(..., H, W, 3)`` or channels first
        :param desired_goal: Images of the same shape
        :param info: The ``info`` of each pair's transition: one dict, or a sequence / array of dicts (one per image)
        :return: Rewards, of the images' leading shape
        :raises ValueError: If ``info`` lacks the positions, or an image is neither its ``info``'s nor a known one
        """
        return reward_from_info(achieved_goal, desired_goal, info, self.distance_threshold)

    def render(self) -> np.ndarray | None:
        """:return: The current image (``render_mode="rgb_array"``)"""
        return self._image.copy() if self.render_mode == "rgb_array" else None

    def close(self) -> None:
        if getattr(self, "_camera", None) is not None:
            self._camera.close()
        self.fetch.close()


def _rgba(colour: Sequence[float] | None) -> np.ndarray | None:
    if colour is None:
        return None
    colour = np.asarray(colour, dtype=np.float32).reshape(-1)
    if colour.shape not in ((3,), (4,)):
        raise ValueError(f"A colour is RGB or RGBA, got {colour.shape[0]} values")
    return np.concatenate([colour, [1.0]]).astype(np.float32) if colour.shape == (3,) else colour
