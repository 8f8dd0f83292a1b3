"""The state of every random generator a training run draws from, so that a saved run resumes exactly."""

import random
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces


def get_random_state(action_space: spaces.Space | None = None) -> dict[str, Any]:
    """
    :param action_space: The model's action space (its generator draws the warm-up actions)
    :return: The states of Python's and NumPy's global generators (NumPy's draws the replay buffer's
        samples), of torch's CPU and CUDA generators (the actor's noise) and of the action space's
    """
    state: dict[str, Any] = {"python": random.getstate(), "numpy": np.random.get_state(), "torch": th.get_rng_state()}
    if th.cuda.is_available():
        state["torch_cuda"] = th.cuda.get_rng_state_all()
    if action_space is not None:
        state["action_space"] = action_space.np_random.bit_generator.state
    return state


def set_random_state(state: dict[str, Any], action_space: spaces.Space | None = None) -> None:
    """
    Restore what ``get_random_state`` returned.

    :param state: The states
    :param action_space: The action space whose generator takes ``state["action_space"]``
    """
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    th.set_rng_state(state["torch"])
    if "torch_cuda" in state and th.cuda.is_available():
        th.cuda.set_rng_state_all(state["torch_cuda"])
    if action_space is not None and "action_space" in state:
        action_space.np_random.bit_generator.state = state["action_space"]
