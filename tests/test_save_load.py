"""Saving and loading models, policies and replay buffers."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit
from stable_baselines3 import SAC
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.crl import ContrastivePolicy
from sb3_contrastive.envs import PointReachEnv
from tests.conftest import FAST, make_point_env


def observations(n: int = 10) -> dict[str, np.ndarray]:
    env = make_point_env()
    obs = [env.reset(seed=seed)[0] for seed in range(n)]
    return {key: np.stack([o[key] for o in obs]) for key in obs[0]}


@pytest.mark.parametrize("ent_coef", [0.0, "auto"])
def test_save_load_same_actions_without_env(tmp_path, ent_coef):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), ent_coef=ent_coef, seed=0, **FAST).learn(300)
    obs = observations()
    actions, _ = model.predict(obs, deterministic=True)
    model.save(tmp_path / "crl")

    loaded = ContrastiveRL.load(tmp_path / "crl")
    assert loaded.env is None and loaded.replay_buffer is None, "evaluating a zip allocates no buffer"
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], actions, rtol=1e-6)
    for a, b in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
        assert th.equal(a, b)
    assert loaded.loss == model.loss and loaded.ent_coef == model.ent_coef
    if ent_coef == "auto":
        assert th.equal(loaded.log_ent_coef, model.log_ent_coef)


def test_save_load_td_objective_restores_target_critic(tmp_path):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), loss="nce+c_learning", seed=0, **FAST).learn(300)
    model.save(tmp_path / "td")
    loaded = ContrastiveRL.load(tmp_path / "td", env=make_point_env())
    assert loaded.critic_target is not None and loaded.policy_kwargs["n_critics"] == 2
    for a, b in zip(model.critic_target.state_dict().values(), loaded.critic_target.state_dict().values(), strict=True):
        assert th.equal(a, b)
    loaded.learn(200)


def test_learn_after_load(tmp_path):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST).learn(300)
    model.save(tmp_path / "crl")
    loaded = ContrastiveRL.load(tmp_path / "crl", env=DummyVecEnv([make_point_env] * 2))
    before = [p.detach().clone() for p in loaded.policy.parameters()]
    loaded.learn(300, reset_num_timesteps=False)
    assert loaded.num_timesteps >= 600 and loaded.replay_buffer.n_envs == 2
    assert any(not th.equal(a, b) for a, b in zip(before, loaded.policy.parameters(), strict=True))


def test_policy_save_load(tmp_path):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST).learn(200)
    obs = observations()
    model.policy.save(tmp_path / "policy.pth")
    policy = ContrastivePolicy.load(tmp_path / "policy.pth")
    np.testing.assert_allclose(
        policy.predict(obs, deterministic=True)[0], model.predict(obs, deterministic=True)[0], rtol=1e-6
    )
    assert policy.state_keys == ["observation"] and policy.critic.n_critics == 1


def test_loading_another_algorithms_zip_is_a_clear_error(tmp_path):
    SAC("MultiInputPolicy", make_point_env(), learning_starts=10, buffer_size=100).save(tmp_path / "sac")
    with pytest.raises(TypeError, match="saved by another algorithm"):
        ContrastiveRL.load(tmp_path / "sac")


def test_replay_buffer_save_load_mid_episode(tmp_path):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST).learn(310)
    episodes, partial = divmod(model.num_timesteps, 20)
    buffer = model.replay_buffer
    assert partial > 1 and buffer.n_transitions == episodes * 20 and buffer.current_states[0] == partial
    model.save_replay_buffer(tmp_path / "buffer")

    fresh = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST)
    fresh.load_replay_buffer(tmp_path / "buffer")
    # The unfinished episode ends at its last stored state instead of being glued to the next reset.
    assert fresh.replay_buffer.n_transitions == episodes * 20 + partial - 1 and fresh.replay_buffer.current_states[0] == 0
    np.testing.assert_array_equal(fresh.replay_buffer.observations["observation"], buffer.observations["observation"])
    fresh.learn(200)
    assert fresh.replay_buffer.n_transitions == episodes * 20 + partial - 1 + 10 * 20

    kept = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST)
    kept.load_replay_buffer(tmp_path / "buffer", truncate_last_traj=False)
    assert kept.replay_buffer.current_states[0] == partial


def test_new_learn_call_ends_the_unfinished_episode():
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST).learn(310)
    episodes, partial = divmod(model.num_timesteps, 20)
    model.learn(8)  # reset_num_timesteps=True resets the env: the unfinished episode must not continue
    assert model.replay_buffer.n_transitions == episodes * 20 + partial - 1
    row = episodes * 21 + partial  # first row written after the reset (a 20-step episode takes 21 rows)
    assert model.replay_buffer.episode_start[row, 0] == row, "the steps after the reset start a new episode"


def test_loading_a_non_contrastive_buffer_is_a_clear_error(tmp_path):
    sac = SAC("MultiInputPolicy", TimeLimit(PointReachEnv(), 20), learning_starts=10, buffer_size=100)
    sac.save_replay_buffer(tmp_path / "sac_buffer")
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST)
    with pytest.raises(TypeError, match="not an EpisodicGoalBuffer"):
        model.load_replay_buffer(tmp_path / "sac_buffer")


def test_optimizer_states_survive_a_round_trip(tmp_path):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), ent_coef="auto", seed=0, **FAST).learn(300)
    model.save(tmp_path / "crl")
    loaded = ContrastiveRL.load(tmp_path / "crl")
    for name in ("actor.optimizer", "critic.optimizer", "ent_coef_optimizer"):
        saved, restored = (model.get_parameters()[name], loaded.get_parameters()[name])
        assert saved["state"], f"{name} has taken steps: its moments are not empty"
        assert saved["param_groups"] == restored["param_groups"]
        for index, moments in saved["state"].items():
            for key, value in moments.items():
                assert th.equal(value, restored["state"][index][key]), (name, index, key)


@pytest.mark.parametrize("ent_coef", [0.0, "auto"])
def test_train_save_load_train_is_training_straight_through(tmp_path, ent_coef):
    """N steps, save with the buffer mid-episode, load on the same env, M steps: the N + M straight run, bit for bit."""
    settings = dict(FAST, ent_coef=ent_coef, seed=3)
    env = DummyVecEnv([make_point_env] * 2)
    # 104 steps per env (13 rounds of train_freq): mid-episode.
    model = ContrastiveRL("MultiInputPolicy", env, **settings).learn(208)
    assert model.replay_buffer.current_states.all()
    model.save(tmp_path / "crl")
    model.save_replay_buffer(tmp_path / "buffer")
    del model
    resumed = ContrastiveRL.load(tmp_path / "crl", env=env, force_reset=False)
    resumed.load_replay_buffer(tmp_path / "buffer", truncate_last_traj=False)
    resumed.learn(192, reset_num_timesteps=False)

    straight = ContrastiveRL("MultiInputPolicy", DummyVecEnv([make_point_env] * 2), **settings).learn(400)
    assert resumed.num_timesteps == straight.num_timesteps == 400 and resumed._n_updates == straight._n_updates
    for (name, a), b in zip(straight.policy.state_dict().items(), resumed.policy.state_dict().values(), strict=True):
        assert th.equal(a, b), name
    for key in straight.observation_space.spaces:
        stored = straight.replay_buffer.get_observations(key)
        np.testing.assert_array_equal(stored, resumed.replay_buffer.get_observations(key))


def saved_buffer(tmp_path, env, **kwargs) -> str:
    model = ContrastiveRL("MultiInputPolicy", env, **{**FAST, **kwargs}).learn(60)
    model.save_replay_buffer(tmp_path / "buffer")
    return str(tmp_path / "buffer.pkl")


class ExtraState(TimeLimit):
    """PointReach with a 3-d observation (xy and a constant): the same goal keys, other shapes."""

    def __init__(self):
        super().__init__(PointReachEnv(), 20)
        space = self.env.observation_space
        self.observation_space = spaces.Dict({**space.spaces, "observation": spaces.Box(-2, 2, (3,), np.float32)})

    def _extend(self, obs):
        return {**obs, "observation": np.append(obs["observation"], np.float32(1.0))}

    def reset(self, **kwargs):
        obs, info = super().reset(**kwargs)
        return self._extend(obs), info

    def step(self, action):
        obs, *rest = super().step(action)
        return self._extend(obs), *rest


@pytest.mark.parametrize(
    ("saved", "message"),
    [
        (lambda tmp: saved_buffer(tmp, make_point_env(), gamma=0.9), r"gamma=0.9, the model has gamma=0.99"),
        (
            lambda tmp: saved_buffer(tmp, make_point_env(), replay_buffer_kwargs=dict(observation_keys=["observation"])),
            r"returns the keys \['observation'\], the model reads",
        ),
        (lambda tmp: saved_buffer(tmp, ExtraState()), r"holds observations .* the model's are"),
        (lambda tmp: saved_buffer(tmp, DummyVecEnv([make_point_env] * 2)), "episodes of 2 envs, the model's env has 1"),
    ],
    ids=["gamma", "keys", "shapes", "n_envs"],
)
def test_load_replay_buffer_refuses_a_buffer_that_does_not_fit(tmp_path, saved, message):
    path = saved(tmp_path)
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST)
    with pytest.raises(ValueError, match=message):
        model.load_replay_buffer(path)
    assert model.replay_buffer.n_transitions == 0, "the model's own buffer is kept"
