"""
Goals that are slices of the state, as the paper's code builds them (``obs_to_goal`` in its
``contrastive/utils.py``): the goal a transition is paired with is part of a future *state*, and the
commanded goal is a vector of that layout with the target written into every slot that must reach it.

On Fetch push the goal is the whole 25-d state and the commanded goal holds the target twice, at the
gripper's slot and at the block's, zeros elsewhere: with this goal the gripper's future position depends
on the action from the first episode on, where an object-only goal does not move until the block does.
"""

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sb3_contrastive.envs.mujoco_images import sparse_reward

# Layout of gymnasium-robotics' Fetch observations: gripper xyz first; with an object, the object's xyz next.
FETCH_GRIPPER = slice(0, 3)
FETCH_OBJECT = slice(3, 6)
FETCH_OBJECT_OFFSET = slice(6, 9)  # the object's position minus the gripper's
# What FetchStateGoal's commanded goal says of the gripper on the object tasks.
FETCH_GRIPPER_GOALS = ("target", "free", "behind")
# How far behind the object's target "behind" puts the gripper: Fetch's block half-width (2.5 cm) and the fingers' (2 cm).
FETCH_BEHIND_DISTANCE = 0.045
FETCH_REACH_DIM = 10  # FetchReach has no object: its goal is the gripper slice, already the env's own


def goal_env_space(env: gym.Env, wrapper: str) -> spaces.Dict:
    """
    :param env: The env a goal wrapper wraps
    :param wrapper: The wrapper's name, for the error
    :return: The env's observation space, a goal env's Dict with ``observation``, ``achieved_goal`` and ``desired_goal``
    """
    space = env.observation_space
    if not isinstance(space, spaces.Dict) or not {"observation", "achieved_goal", "desired_goal"} <= set(space.spaces):
        raise TypeError(f"{wrapper} needs a goal env's Dict space (observation, achieved_goal, desired_goal), got {space}.")
    return space


class StateGoalWrapper(gym.ObservationWrapper):
    """
    Replace a goal env's goals by parts of its state: ``achieved_goal = observation[goal_slice]`` and
    ``desired_goal`` the same layout with the env's target written into each of ``target_slots``
    (positions within the goal vector), ``fill`` values at other positions and zeros elsewhere.

    Success is unchanged (``info["is_success"]`` from the env); ``compute_reward`` compares the
    ``success_slot`` part of both goals, so that reward-based relabelling (HER) scores a relabelled goal as
    the env would score its object.

    :param env: A goal env with ``observation``, ``achieved_goal`` and ``desired_goal`` vectors
    :param goal_slice: Part of ``observation`` that is the goal: a slice, or the indices of its entries, in order
    :param target_slots: Positions within the goal that the target fills (each as long as the env's goal)
    :param success_slot: Position within the goal whose distance to the target decides success
    :param distance_threshold: Success radius (default: the env's ``distance_threshold``)
    :param fill: Constant entries of the commanded goal, ``{index within the goal: value}``
    """

    def __init__(
        self,
        env: gym.Env,
        goal_slice: slice | Sequence[int],
        target_slots: Sequence[slice],
        success_slot: slice,
        distance_threshold: float | None = None,
        fill: dict[int, float] | None = None,
    ):
        super().__init__(env)
        space = goal_env_space(env, type(self).__name__)
        state_space = space["observation"]
        if not isinstance(goal_slice, slice):
            goal_slice = np.asarray(goal_slice, dtype=np.int64)
        goal_dim = len(np.arange(state_space.shape[0])[goal_slice])
        target_dim = space["desired_goal"].shape[0]
        for slot in [*target_slots, success_slot]:
            if len(range(*slot.indices(goal_dim))) != target_dim:
                raise ValueError(f"Goal slot {slot} of a {goal_dim}-d goal does not hold the env's {target_dim}-d target.")
        self.goal_slice = goal_slice
        self.target_slots = list(target_slots)
        self.success_slot = success_slot
        self.fill = dict(fill or {})
        self.distance_threshold = (
            float(env.get_wrapper_attr("distance_threshold")) if distance_threshold is None else distance_threshold
        )
        goal_space = spaces.Box(-np.inf, np.inf, shape=(goal_dim,), dtype=state_space.dtype)
        self.observation_space = spaces.Dict({**space.spaces, "achieved_goal": goal_space, "desired_goal": goal_space})

    def commanded_goal(self, target: np.ndarray) -> np.ndarray:
        """
        :param target: The env's desired goal, ``(..., D)``
        :return: The goal vector that commands it, ``(..., goal_dim)``
        """
        goal = np.zeros((*target.shape[:-1], self.observation_space["desired_goal"].shape[0]), dtype=target.dtype)
        for index, value in self.fill.items():
            goal[..., index] = value
        for slot in self.target_slots:
            goal[..., slot] = target
        return goal

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return {
            **observation,
            "achieved_goal": observation["observation"][self.goal_slice].copy(),
            "desired_goal": self.commanded_goal(observation["desired_goal"]),
        }

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """
        :return: 0 where the success slots are within the threshold, -1 elsewhere, vectorised over leading axes
        """
        achieved, desired = np.asarray(achieved_goal), np.asarray(desired_goal)
        return sparse_reward(achieved[..., self.success_slot], desired[..., self.success_slot], self.distance_threshold)


class FetchStateGoal(StateGoalWrapper):
    """
    The paper's goals on gymnasium-robotics' Fetch tasks (its ``fetch_envs.py``): with an object (push,
    slide, pick and place) the goal is the whole state and the commanded goal holds the target at the
    gripper's and at the object's slots; on reach the goal stays the gripper's xyz.
    ``python -m sb3_contrastive.zoo train --env FetchPush-v4`` uses it through the yaml's ``env_wrapper``.

    :param env: ``gym.make("FetchPush-v4")`` or another Fetch task
    :param gripper: With an object: ``"target"`` (the paper's: the commanded goal puts the gripper at the target and,
        with zeros in the gripper-to-object offset, on the object), ``"free"`` (the goal leaves out the gripper's
        position and its offset to the object, so that nothing commands where the gripper ends) or ``"behind"`` (the
        whole state, the gripper commanded ``behind_distance`` short of the target on the line from the object's
        start to it, where a gripper that pushed the object there stops, and the offset to the object to match)
    :param behind_distance: With ``gripper="behind"``: how far short of the target the gripper is commanded (m)
    :param hold: Once the object is within ``distance_threshold`` of its target (the env's success), command the
        gripper where it is: the goal's gripper slots and its gripper-to-object offset take the state's, so that the
        commanded state is the one the arm is in with the object at its target and staying there is what reaches it.
        Off (the paper's goal, fixed for the episode), a gripper commanded onto the target pushes the object on when it
        gets there (``benchmarks/experiments/push_hold.md``). Needs an object task and a goal with the gripper's slots.
    """

    def __init__(
        self, env: gym.Env, gripper: str = "target", behind_distance: float = FETCH_BEHIND_DISTANCE, hold: bool = False
    ):
        if gripper not in FETCH_GRIPPER_GOALS:
            raise ValueError(f"Unknown gripper goal {gripper!r}: choose one of {FETCH_GRIPPER_GOALS}.")
        state_dim = env.observation_space["observation"].shape[0]  # type: ignore[index]
        if hold and (state_dim == FETCH_REACH_DIM or gripper == "free"):
            raise ValueError(
                "hold=True commands the gripper where it is once the object is at its target: it needs an object task "
                f"(push, slide, pick and place) and a goal with the gripper's slots, not gripper={gripper!r} on a "
                f"{state_dim}-d state."
            )
        if state_dim == FETCH_REACH_DIM:
            super().__init__(env, FETCH_GRIPPER, [FETCH_GRIPPER], FETCH_GRIPPER)
        elif gripper in ("target", "behind"):
            super().__init__(env, slice(0, state_dim), [FETCH_GRIPPER, FETCH_OBJECT], FETCH_OBJECT)
        else:
            gripper_entries = {*range(state_dim)[FETCH_GRIPPER], *range(state_dim)[FETCH_OBJECT_OFFSET]}
            kept = [index for index in range(state_dim) if index not in gripper_entries]
            object_slot = slice(kept.index(FETCH_OBJECT.start), kept.index(FETCH_OBJECT.start) + 3)
            super().__init__(env, kept, [object_slot], object_slot)
        self.gripper = gripper
        self.behind_distance = behind_distance
        self.hold = hold
        self._push_direction: np.ndarray | None = None  # the episode's, from the object's start to the target (xy)

    def reset(self, **kwargs: Any) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        self._push_direction = None
        return super().reset(**kwargs)

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        goals = super().observation(observation)
        state, target = observation["observation"], observation["desired_goal"]
        if self.gripper == "behind" and state.shape[0] != FETCH_REACH_DIM:
            if self._push_direction is None:
                offset = target - state[FETCH_OBJECT]
                offset[2] = 0.0
                self._push_direction = offset / max(float(np.linalg.norm(offset)), 1e-6)
            behind = self.behind_distance * self._push_direction
            goals["desired_goal"][FETCH_GRIPPER] = target - behind
            goals["desired_goal"][FETCH_OBJECT_OFFSET] = behind  # the object's position minus the gripper's
        if self.hold and np.linalg.norm(state[FETCH_OBJECT] - target) < self.distance_threshold:
            goals["desired_goal"][FETCH_GRIPPER] = state[FETCH_GRIPPER]
            goals["desired_goal"][FETCH_OBJECT_OFFSET] = state[FETCH_OBJECT_OFFSET]
        return goals


class AtRestGoal(gym.ObservationWrapper):
    """
    Goals that say "be at the target, at rest": both goals get state entries that must be zero there (velocities,
    typically), the achieved goal ``observation[rest_indices]`` after the env's own achieved goal, the commanded goal
    zeros after the env's target. The paper code's Fetch goals (``FetchStateGoal``) command zero velocities in the same
    way; with a position-only goal, a state that passes through the target at speed is as good a future goal as one
    that stays there.

    Success is unchanged (``info["is_success"]`` from the env); ``compute_reward`` scores the env's own goal part
    with the env's ``compute_reward``, so that reward-based relabelling (HER) scores a goal as the env would.

    :param env: A goal env with ``observation``, ``achieved_goal`` and ``desired_goal`` vectors
    :param rest_indices: Entries of ``observation`` that are zero at the commanded goal (default: the env's
        ``velocity_indices``, which ``sb3_contrastive/ArmReach-v0`` declares: its joint speeds, entries 4 and 5)
    """

    def __init__(self, env: gym.Env, rest_indices: Sequence[int] | None = None):
        super().__init__(env)
        space = goal_env_space(env, type(self).__name__)
        if rest_indices is None:
            try:
                rest_indices = env.get_wrapper_attr("velocity_indices")
            except AttributeError:
                raise ValueError(
                    f"{env} declares no velocity_indices: pass AtRestGoal the observation entries that are zero at rest."
                ) from None
        state_dim, target_dim = space["observation"].shape[0], space["desired_goal"].shape[0]
        self.rest_indices = np.asarray(rest_indices, dtype=np.int64).reshape(-1)
        if len(self.rest_indices) == 0 or self.rest_indices.min() < 0 or self.rest_indices.max() >= state_dim:
            raise ValueError(
                f"rest_indices {list(rest_indices)} must be a non-empty list of entries of the {state_dim}-d observation."
            )
        # The env's own goal part, as StateGoalWrapper names it: GoalDistanceInfo measures the distance over it.
        self.success_slot = slice(0, target_dim)
        goal_space = spaces.Box(-np.inf, np.inf, shape=(target_dim + len(self.rest_indices),), dtype=np.float32)
        self.observation_space = spaces.Dict({**space.spaces, "achieved_goal": goal_space, "desired_goal": goal_space})

    def observation(self, observation: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        rest = observation["observation"][self.rest_indices]
        return {
            **observation,
            "achieved_goal": np.concatenate([observation["achieved_goal"], rest]).astype(np.float32),
            "desired_goal": np.concatenate([observation["desired_goal"], np.zeros_like(rest)]).astype(np.float32),
        }

    def compute_reward(self, achieved_goal: np.ndarray, desired_goal: np.ndarray, info: Any) -> np.ndarray:
        """
        :return: The env's reward for the env's own goal part of both goals, vectorised over leading axes
        """
        achieved, desired = np.asarray(achieved_goal), np.asarray(desired_goal)
        return self.env.get_wrapper_attr("compute_reward")(
            achieved[..., self.success_slot], desired[..., self.success_slot], info
        )
