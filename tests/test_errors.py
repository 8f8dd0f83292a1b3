"""Bad input gets an error that says what is wrong and how to fix it."""

import re

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_contrastive import ContrastiveRL, EpisodicGoalBuffer
from sb3_contrastive.common.datasets import collect_episodes, save_episodes_npz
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
        (
            spaces.Dict({"observation": BOX, "achieved_goal": BOX, "desired_goal": spaces.Box(-1, 1, (2,))}),
            ACTION,
            ValueError,
            "must describe the same quantity",
        ),
        (GOAL_SPACE, spaces.Box(-np.inf, np.inf, (2,), np.float32), ValueError, "unbounded"),
        (GOAL_SPACE, spaces.Discrete(3), TypeError, "continuous Box action space"),
    ],
)
def test_wrong_spaces(observation_space, action_space, error, message):
    with pytest.raises(error, match=message):
        ContrastiveRL("MultiInputPolicy", SpacesEnv(observation_space, action_space), **FAST)


def test_keys_are_configurable():
    space = spaces.Dict({"proprio": BOX, "object": BOX, "target": BOX})
    model = ContrastiveRL(
        "MultiInputPolicy",
        SpacesEnv(space, ACTION),
        **{**FAST, "policy_kwargs": dict(state_keys=["proprio"], achieved_goal_key="object", goal_key="target")},
    )
    assert model.replay_buffer.achieved_goal_key == "object" and model.replay_buffer.observation_keys == ["proprio", "target"]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        (dict(loss="bce"), "Unknown critic loss"),
        (dict(random_goal_fraction=2.0), "random_goal_fraction"),
        (dict(gamma=1.0), "strictly between 0 and 1"),
        (dict(precision="float16"), r"Unknown precision 'float16': choose one of \('float32', 'bfloat16'\)"),
    ],
)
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


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        (dict(tau=1.5, loss="c_learning"), ValueError, r"tau must lie in \[0, 1\], got 1.5"),
        (dict(bc_coef=-0.1), ValueError, r"bc_coef must lie in \[0, 1\], got -0.1"),
        (dict(relabel_epsilon=-1.0), ValueError, r"relabel_epsilon must be None \(no filter\) or >= 0, got -1.0"),
        (dict(ent_coef="auto_0"), ValueError, "The initial value of ent_coef must be positive, got 'auto_0'"),
        (dict(replay_buffer_class=DictReplayBuffer), TypeError, "replay_buffer_class must subclass EpisodicGoalBuffer"),
        (dict(transitions_per_episode=0), ValueError, r"transitions_per_episode must be an int from 1 .* got 0"),
        (dict(transitions_per_episode=FAST["batch_size"] + 1), ValueError, r"to batch_size \(\d+\)"),
    ],
)
def test_wrong_settings(kwargs, error, message):
    with pytest.raises(error, match=message):
        ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, **kwargs})


def test_episode_longer_than_its_column():
    buffer = EpisodicGoalBuffer(10, GOAL_SPACE, ACTION, device="cpu")
    obs = {key: np.zeros((1, 3), np.float32) for key in GOAL_SPACE.spaces}
    with pytest.warns(UserWarning, match="An episode of 13 states does not fit in the 10 rows each env has"):
        for step in range(12):
            buffer.add(obs, obs, np.zeros((1, 2)), np.zeros(1), np.array([step == 11]), [{}])
    assert buffer.n_transitions == 0, "the episode was dropped, not stored truncated"
    episode = {key: np.zeros((12, 3), np.float32) for key in GOAL_SPACE.spaces}
    with pytest.raises(ValueError, match="An episode of 12 states does not fit in the 10 rows each env has: increase"):
        buffer.add_episode(episode, np.zeros((11, 2)))


def test_buffer_of_other_n_envs_is_refused_at_learn(tmp_path):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST).learn(100)
    model.save(tmp_path / "crl")
    two_envs = ContrastiveRL.load(tmp_path / "crl", env=DummyVecEnv([make_point_env] * 2))
    two_envs.replay_buffer = model.replay_buffer  # e.g. carried over by hand
    with pytest.raises(ValueError, match="holds episodes of 1 envs but the env has 2"):
        two_envs.learn(100, reset_num_timesteps=False)


def test_dataset_over_the_buffers_capacity(tmp_path):
    save_episodes_npz(tmp_path / "data.npz", collect_episodes(make_point_env(), 5, seed=0))
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "buffer_size": 50})
    with pytest.raises(ValueError, match="The dataset holds 105 states but the buffer only 50: raise buffer_size"):
        model.load_dataset(tmp_path / "data.npz")


def test_nan_action_is_a_clear_error():
    buffer = EpisodicGoalBuffer(100, GOAL_SPACE, ACTION, device="cpu")
    obs = {key: np.zeros((1, 3), np.float32) for key in GOAL_SPACE.spaces}
    with pytest.raises(ValueError, match="An action holds NaN or inf: the policy diverged"):
        buffer.add(obs, obs, np.array([[0.1, np.nan]]), np.zeros(1), np.zeros(1, bool), [{}])
    assert buffer.size() == 0, "nothing was stored"
    # In a dataset: refused before anything is stored.
    episodes = collect_episodes(make_point_env(), 2, seed=0)
    episodes[1].actions[3, 0] = np.nan
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST)
    with pytest.raises(ValueError, match="The dataset holds NaN or inf actions: remove or repair those episodes"):
        model.load_dataset(episodes)
    assert model.replay_buffer.size() == 0


def test_non_finite_critic_loss_is_a_clear_error():
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "gradient_steps": 1}, learning_rate=1e6)
    with pytest.raises(FloatingPointError, match="The critic loss became nan after 2 gradient steps: lower the learning"):
        model.learn(400)


STATE_TOWERS = {"net_arch": [32, 32]}


@pytest.mark.parametrize(
    ("kwargs", "option"),
    [
        # Algorithm options that the chosen objective has no use for.
        (dict(logsumexp_coef=0.1), "logsumexp_coef"),  # the NCE loss has no logsumexp regulariser
        (dict(loss="td_infonce", logsumexp_coef=0.1), "logsumexp_coef"),
        (dict(tau=0.01), "tau"),  # no target critic without a TD loss
        (dict(target_entropy=-2.0), "target_entropy"),  # a fixed ent_coef
        # Policy options of another critic.
        (dict(policy_kwargs={**STATE_TOWERS, "initial_temperature": 0.5}), "initial_temperature"),  # the dot energy
        (dict(policy_kwargs={**STATE_TOWERS, "density_min_std": 0.1}), "density_min_std"),
        (dict(policy_kwargs={**STATE_TOWERS, "decoder_channels": (64, 32, 16, 8)}), "decoder_channels"),
        (dict(loss="model_based", policy_kwargs={**STATE_TOWERS, "energy": "l2"}), "energy"),
        (dict(loss="model_based", policy_kwargs={**STATE_TOWERS, "normalize_repr": True}), "normalize_repr"),
        (dict(loss="model_based", policy_kwargs={**STATE_TOWERS, "repr_dim": 16}), "repr_dim"),
        (dict(policy_kwargs={**STATE_TOWERS, "target_critic": True}), "target_critic"),  # nothing reads it
        (dict(loss="c_learning", policy_kwargs={**STATE_TOWERS, "target_critic": False}), "target_critic"),
        (dict(loss="c_learning", policy_kwargs={**STATE_TOWERS, "goal_conditioned_critic": True}), "goal_conditioned_critic"),
    ],
)
def test_an_option_the_configuration_does_not_use_is_refused_by_name(kwargs, option):
    message = rf"^{re.escape(option)} is set, which this configuration cannot honour: .+; leave it at .+ \(or unset\)"
    with pytest.raises(ValueError, match=message):
        ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, **kwargs})


@pytest.mark.parametrize(
    "kwargs",
    [
        dict(loss="cpc", logsumexp_coef=0.1),
        dict(loss="c_learning", tau=0.01, policy_kwargs={**STATE_TOWERS, "target_critic": True}),
        dict(ent_coef="auto", target_entropy=-2.0),
        dict(policy_kwargs={**STATE_TOWERS, "energy": "cosine", "initial_temperature": 0.5}),
        dict(loss="model_based", policy_kwargs={**STATE_TOWERS, "density_min_std": 0.1}),
        dict(loss="td_infonce", policy_kwargs={**STATE_TOWERS, "goal_conditioned_critic": False}),
    ],
)
def test_the_same_options_are_taken_where_the_configuration_uses_them(kwargs):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, **kwargs})
    for name, value in kwargs.pop("policy_kwargs", {}).items():
        assert getattr(model.policy, name) == value, name
    for name, value in kwargs.items():
        assert getattr(model, name) == value, name
