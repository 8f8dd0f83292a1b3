"""
What the image goal envs of MuJoCo scenes (``fetch_image``, ``sawyer``) share.

- ``OffscreenCamera``: a fixed free camera that renders ``image_size x image_size`` uint8 images
  offscreen, set up for a software (CPU) renderer: no multisampling, shadows or reflections, and sites
  hidden. Every open camera is closed at exit, before MuJoCo terminates EGL (else EGL prints errors).
- ``preserved_state``: place the scene elsewhere (at the goal) in a ``with`` block, render it, and have
  the simulator's state put back exactly afterwards, the solver's warm start included.
- ``goal_info`` and ``reward_from_info``: a 3-D render does not give positions back, so each step's
  ``info`` carries them, with a digest of both images, and ``RENDERED_GOALS`` keeps the position behind
  every image digest that the image envs of this process have returned. The sparse reward reads the
  positions from the ``info`` where its images are the ones given, else from ``RENDERED_GOALS`` (a
  relabelled goal: hindsight relabelling such as SB3's HER pairs a transition with a later achieved
  image); an image of neither raises instead of being scored as another goal.
"""

import atexit
import weakref
from collections.abc import Iterator
from contextlib import contextmanager
from itertools import compress
from typing import Any
from zlib import crc32

import mujoco
import numpy as np

from sb3_contrastive.envs.image_layout import channels_last

CAMERA_KEYS = ("lookat", "distance", "azimuth", "elevation")
STATE_SPEC = mujoco.mjtState.mjSTATE_INTEGRATION  # time, qpos, qvel, act, warm start, mocap, controls, forces, ...
INFO_KEYS = ("achieved_position", "desired_position", "achieved_goal_digest", "desired_goal_digest")

# Cameras with an open renderer, all closed by one exit handler (registered once MuJoCo has registered
# its own, at the first renderer, so that it runs before MuJoCo terminates EGL).
_OPEN: "weakref.WeakSet[OffscreenCamera]" = weakref.WeakSet()
_exit_handler_registered = False


class OffscreenCamera:
    """
    A free camera (``mjCAMERA_FREE``) that renders a model's scene offscreen. The renderer is made at the
    first ``render``: a state env that never renders opens no GL context. Its offscreen buffer has the
    image's size and no multisampling (3x faster on a CPU renderer; the edges are not anti-aliased), the
    model's visual settings are restored right after, and shadows and reflections are off.

    :param model: The MuJoCo model
    :param image_size: Side of the images, in pixels
    :param camera: The free camera: ``lookat`` (xyz), ``distance``, ``azimuth`` and ``elevation`` (degrees)
    :param hide_sites: Whether to hide every site (goal markers and the like)
    """

    def __init__(self, model: mujoco.MjModel, image_size: int, camera: dict[str, Any], hide_sites: bool = True):
        if set(camera) != set(CAMERA_KEYS):
            raise ValueError(f"A camera is a dict of {', '.join(CAMERA_KEYS)}, got the keys {sorted(camera)}.")
        self.model = model
        self.image_size = image_size
        self.camera = mujoco.MjvCamera()
        self.camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self.camera.lookat[:] = camera["lookat"]
        self.camera.distance = camera["distance"]
        self.camera.azimuth = camera["azimuth"]
        self.camera.elevation = camera["elevation"]
        self.scene_option = mujoco.MjvOption()
        if hide_sites:
            self.scene_option.sitegroup[:] = 0
        self._renderer: mujoco.Renderer | None = None

    def _open(self) -> mujoco.Renderer:
        visual = self.model.vis
        saved = (visual.global_.offwidth, visual.global_.offheight, visual.quality.offsamples)
        visual.global_.offwidth = visual.global_.offheight = self.image_size
        visual.quality.offsamples = 0
        try:  # the model's settings only count when the renderer is made
            renderer = mujoco.Renderer(self.model, self.image_size, self.image_size)
        finally:
            visual.global_.offwidth, visual.global_.offheight, visual.quality.offsamples = saved
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        global _exit_handler_registered
        if not _exit_handler_registered:
            atexit.register(_close_all)
            _exit_handler_registered = True
        _OPEN.add(self)
        return renderer

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """
        :param data: The simulator's data, with positions computed (``mj_forward`` or ``mj_fwdPosition``)
        :return: The camera's image of the scene, ``image_size x image_size x 3`` uint8 (a copy)
        """
        if self._renderer is None:
            self._renderer = self._open()
        self._renderer.update_scene(data, camera=self.camera, scene_option=self.scene_option)
        return self._renderer.render().copy()

    def close(self) -> None:
        """Free the renderer (a later ``render`` makes a new one)."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        _OPEN.discard(self)


def _close_all() -> None:
    for camera in list(_OPEN):
        camera.close()


def get_state(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """
    :param model: The MuJoCo model
    :param data: The simulator's data
    :return: The integration state (``mjSTATE_INTEGRATION``), a new array
    """
    state = np.empty(mujoco.mj_stateSize(model, STATE_SPEC))
    mujoco.mj_getState(model, data, state, STATE_SPEC)
    return state


def set_state(model: mujoco.MjModel, data: mujoco.MjData, state: np.ndarray) -> None:
    """
    Set an integration state exactly, and every quantity derived from it (positions, velocities,
    contacts, sensors) with ``mj_forward``. As ``mj_forward`` also rewrites the solver's warm start, the
    state is set again after it: the next steps are those from ``state``, bit for bit.

    :param model: The MuJoCo model
    :param data: The simulator's data
    :param state: A state of ``get_state``
    """
    mujoco.mj_setState(model, data, state, STATE_SPEC)
    mujoco.mj_forward(model, data)
    mujoco.mj_setState(model, data, state, STATE_SPEC)


@contextmanager
def preserved_state(model: mujoco.MjModel, data: mujoco.MjData) -> Iterator[np.ndarray]:
    """
    A ``with`` block in which the simulator may be moved and stepped at will (to render the goal): its
    integration state is put back exactly after it, with ``set_state``, even if the block raises.

    :param model: The MuJoCo model
    :param data: The simulator's data
    :return: The saved state (``get_state``)
    """
    state = get_state(model, data)
    try:
        yield state
    finally:
        set_state(model, data, state)


class GoalImageRegistry:
    """
    The position behind each goal image an env has returned, by image digest, for scoring relabelled
    image goals. One registry serves the envs of a process (``RENDERED_GOALS``): SB3's ``HerReplayBuffer``
    calls ``compute_reward`` on env 0 only, which then scores the images of every env of a ``DummyVecEnv``
    (in a ``SubprocVecEnv`` each worker knows only its own). Images that render alike (positions less than a
    pixel apart) share a digest and keep the last position registered. The oldest entries go beyond
    ``capacity``.

    :param capacity: Most digests kept (default: SB3's default replay buffer size, in env steps)
    """

    def __init__(self, capacity: int = 1_000_000):
        self.capacity = capacity
        self._positions: dict[int, tuple[float, ...]] = {}

    def __len__(self) -> int:
        return len(self._positions)

    def add(self, digest: int, position: np.ndarray) -> None:
        """
        :param digest: ``image_digest`` of an image
        :param position: What that image shows at the goal's place (the gripper or object xyz, or the goal's)
        """
        self._positions.pop(digest, None)  # re-added last: the newest entries are the last to go
        self._positions[digest] = tuple(float(x) for x in position)
        if len(self._positions) > self.capacity:
            del self._positions[next(iter(self._positions))]

    def get(self, digest: int) -> tuple[float, ...] | None:
        """:return: The position registered for ``digest``, or None"""
        return self._positions.get(digest)


RENDERED_GOALS = GoalImageRegistry()


def image_digest(images: np.ndarray) -> np.ndarray:
    """
    :param images: uint8 images, ``(..., H, W, 3)``
    :return: The CRC-32 of each image, int64, of the images' leading shape
    """
    images = np.ascontiguousarray(images, dtype=np.uint8)
    flat = images.reshape(-1, int(np.prod(images.shape[-3:])))
    return np.array([crc32(row.tobytes()) for row in flat], dtype=np.int64).reshape(images.shape[:-3])


def goal_info(
    achieved_image: np.ndarray, desired_image: np.ndarray, achieved_position: np.ndarray, desired_position: np.ndarray
) -> dict[str, Any]:
    """
    :param achieved_image: The ``achieved_goal`` image of a step, ``H x W x 3`` uint8
    :param desired_image: The ``desired_goal`` image of the step
    :param achieved_position: What the goal is about (the gripper or the object), xyz
    :param desired_position: The goal's xyz
    :return: The entries of the step's ``info`` that ``reward_from_info`` reads: both positions (float64
        copies) and both images' digests (``achieved_goal_digest``, ``desired_goal_digest``), which are also
        added to ``RENDERED_GOALS``
    """
    info = {
        "achieved_position": np.array(achieved_position, dtype=np.float64),
        "desired_position": np.array(desired_position, dtype=np.float64),
        "achieved_goal_digest": int(image_digest(achieved_image)),
        "desired_goal_digest": int(image_digest(desired_image)),
    }
    _register(info)
    return info


def _register(info: dict[str, Any]) -> None:
    RENDERED_GOALS.add(info["achieved_goal_digest"], info["achieved_position"])
    RENDERED_GOALS.add(info["desired_goal_digest"], info["desired_position"])


def sparse_reward(achieved_position: np.ndarray, desired_position: np.ndarray, distance_threshold: float) -> np.ndarray:
    """
    :param achieved_position: Positions, ``(..., D)``
    :param desired_position: Goal positions, ``(..., D)``
    :param distance_threshold: Success radius
    :return: 0 within ``distance_threshold`` of the goal, -1 elsewhere, float64, of the leading shape
    """
    distance = np.linalg.norm(np.asarray(achieved_position, dtype=np.float64) - desired_position, axis=-1)
    return (distance < distance_threshold).astype(np.float64) - 1.0


def reward_from_info(achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any, distance_threshold: float) -> np.ndarray:
    """
    The sparse reward of image goals, vectorised. Each image's position is that of the ``info`` of its pair
    where the image is the one that ``info`` came with (see ``goal_info``), else the one ``RENDERED_GOALS``
    holds for it: a relabelled goal, or no info at all (SB3's ``HerReplayBuffer`` passes empty dicts unless
    ``copy_info_dict=True``).

    :param achieved_goal: Images, ``(..., H, W, 3)`` or channels first, ``(..., 3, H, W)``
    :param desired_goal: Images of the same shape
    :param info: The ``info`` of each pair's transition: None or one dict (for every pair), or a sequence /
        array of dicts, one per pair
    :param distance_threshold: Success radius
    :return: 0 within ``distance_threshold`` of the goal, -1 elsewhere, float64, of the images' leading shape
    :raises ValueError: If the infos are not one per pair of images, or if an image is neither its ``info``'s
        nor one that the image envs of this process returned
    """
    achieved_goal, desired_goal = channels_last(achieved_goal), channels_last(desired_goal)
    if achieved_goal.ndim < 3 or achieved_goal.shape != desired_goal.shape:
        raise ValueError(
            f"achieved_goal and desired_goal must be images of one shape (..., H, W, 3), got {achieved_goal.shape} and "
            f"{desired_goal.shape}: pass the goals the env returned."
        )
    batch_shape = achieved_goal.shape[:-3]
    n_pairs = int(np.prod(batch_shape))
    if info is None or isinstance(info, dict):
        infos = [info or {}] * n_pairs
    else:
        infos = np.asarray(info, dtype=object).ravel().tolist()
    if len(infos) != n_pairs or not all(isinstance(item, dict) for item in infos):
        raise ValueError(
            f"compute_reward takes None, one info dict, or one dict per pair of images, and got {len(infos)} items for "
            f"{n_pairs} pairs: pass the infos the env returned with the images."
        )
    complete = [all(key in item for key in INFO_KEYS) for item in infos]
    for item in compress(infos, complete):  # a process that loaded a saved buffer learns its transitions' images here
        _register(item)
    positions = []
    for which, images in (("achieved", achieved_goal), ("desired", desired_goal)):
        found = []
        for digest, item, has_keys in zip(image_digest(images).ravel().tolist(), infos, complete, strict=True):
            own = has_keys and digest == item[f"{which}_goal_digest"]
            position = item[f"{which}_position"] if own else RENDERED_GOALS.get(digest)
            if position is None:
                raise ValueError(
                    f"A {which} goal image is neither the one its info came with nor one that the image envs of this "
                    "process returned, so its position is unknown: relabel goals with images these envs rendered (with "
                    "HER, use a DummyVecEnv: HER scores rewards on env 0, and a SubprocVecEnv worker knows only its own)."
                )
            found.append(position)
        positions.append(np.array(found, dtype=np.float64).reshape(*batch_shape, -1))
    return sparse_reward(positions[0], positions[1], distance_threshold)
