"""Checks that an env's spaces fit goal-conditioned contrastive RL, with errors that say how to fix them."""

from collections.abc import Sequence

import numpy as np
from gymnasium import spaces

STATE_KEYS = ("observation",)
GOAL_KEY = "desired_goal"
ACHIEVED_GOAL_KEY = "achieved_goal"


def check_goal_env_spaces(
    observation_space: spaces.Space,
    action_space: spaces.Space,
    state_keys: Sequence[str] = STATE_KEYS,
    goal_key: str = GOAL_KEY,
    achieved_goal_key: str = ACHIEVED_GOAL_KEY,
) -> None:
    """
    Raise a ``ValueError`` or ``TypeError`` that names the problem and its fix when the spaces cannot be used.

    :param observation_space: The env's observation space (must be a ``spaces.Dict``)
    :param action_space: The env's action space (must be a bounded ``spaces.Box``)
    :param state_keys: Observation keys of the state
    :param goal_key: Observation key of the commanded goal
    :param achieved_goal_key: Observation key of the goal a state achieves
    """
    required = [*state_keys, goal_key, achieved_goal_key]
    if not isinstance(observation_space, spaces.Dict):
        raise TypeError(
            f"ContrastiveRL needs a goal-conditioned env whose observation space is a Dict with keys {required}, "
            f"got {observation_space}: return such a dict from the env (as gymnasium-robotics GoalEnvs do)."
        )
    missing = [key for key in required if key not in observation_space.spaces]
    if missing:
        raise KeyError(
            f"The observation space has keys {list(observation_space.spaces)} but lacks {missing}: "
            "rename the env's keys or pass state_keys / goal_key / achieved_goal_key in policy_kwargs."
        )
    goal_shape, achieved_shape = observation_space[goal_key].shape, observation_space[achieved_goal_key].shape
    if goal_shape != achieved_shape:
        raise ValueError(
            f"The goal {goal_key!r} has shape {goal_shape} but the achieved goal {achieved_goal_key!r} has shape "
            f"{achieved_shape}: relabelling puts achieved goals in the goal slot, so both must describe the same quantity."
        )
    if not isinstance(action_space, spaces.Box):
        raise TypeError(f"ContrastiveRL needs a continuous Box action space, got {action_space}.")
    if not (np.isfinite(action_space.low).all() and np.isfinite(action_space.high).all()):
        raise ValueError(
            f"The action space {action_space} is unbounded, but the actor squashes actions with tanh into the bounds: "
            "give the env finite action bounds (e.g. [-1, 1]) and scale the actions inside it."
        )
