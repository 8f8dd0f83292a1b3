"""Bad input gets an error that says what is wrong and how to fix it."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from sb3_contrastive import ContrastiveRL
from tests.conftest import FAST, make_point_env


class SpacesEnv(gym.Env):
    """An env that only declares its spaces."""

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space):
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed=None, options=None):
        return self.observation_space.sample(), {}

    def step(self, action):
        return self.observation_space.sample(), 0.0, False, False, {}


BOX = spaces.Box(-1, 1, (3,), np.float32)
ACTION = spaces.Box(-1, 1, (2,), np.float32)
GOAL_SPACE = spaces.Dict({"observation": BOX, "achieved_goal": BOX, "desired_goal": BOX})


@pytest.mark.parametrize(
    ("observation_space", "action_space", "error", "message"),
    [
        (BOX, ACTION, TypeError, "observation space is a Dict"),
        (spaces.Dict({"observation": BOX, "desired_goal": BOX}), ACTION, KeyError, r"lacks \['achieved_goal'\]"),
        (spaces.Dict({"observation": BOX, "achieved_goal": BOX, "desired_goal": spaces.Box(-1, 1, (2,))}), ACTION,
         ValueError, "must describe the same quantity"),
        (GOAL_SPACE, spaces.Box(-np.inf, np.inf, (2,), np.float32), ValueError, "unbounded"),
        (GOAL_SPACE, spaces.Discrete(3), TypeError, "continuous Box action space"),
    ],
)
def test_wrong_spaces(observation_space, action_space, error, message):
    with pytest.raises(error, match=message):
        ContrastiveRL("MultiInputPolicy", SpacesEnv(observation_space, action_space), **FAST)


def test_keys_are_configurable():
    space = spaces.Dict({"proprio": BOX, "object": BOX, "target": BOX})
    model = ContrastiveRL("MultiInputPolicy", SpacesEnv(space, ACTION), **{
        **FAST, "policy_kwargs": dict(state_keys=["proprio"], achieved_goal_key="object", goal_key="target")})
    assert model.replay_buffer.achieved_goal_key == "object" and model.replay_buffer.observation_keys == ["proprio", "target"]


@pytest.mark.parametrize(("kwargs", "message"), [(dict(loss="bce"), "Unknown critic loss"),
                                                  (dict(random_goal_fraction=2.0), "random_goal_fraction"),
                                                  (dict(gamma=1.0), "strictly between 0 and 1")])
def test_wrong_arguments(kwargs, message):
    with pytest.raises(ValueError, match=message):
        ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, **kwargs})


def test_nan_observation_is_a_clear_error():
    class NanEnv(gym.Wrapper):
        def step(self, action):
            obs, *rest = self.env.step(action)
            obs["observation"][0] = np.nan
            return obs, *rest

    model = ContrastiveRL("MultiInputPolicy", NanEnv(make_point_env()), **FAST)
    with pytest.raises(ValueError, match="NaN or inf in observation key 'observation'"):
        model.learn(50)
