"""What one gradient step reads and writes: VecNormalize statistics in the sampled batch, and which parameters move."""

import copy

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import sb3_contrastive.crl.losses as losses_module
from sb3_contrastive import ContrastiveRL
from tests.conftest import FAST, make_point_env


class ShiftedGoals(gym.ObservationWrapper):
    """PointReach with the commanded goal on another scale (x 3 + 5) than the achieved one: their statistics differ."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        box = spaces.Box(-np.inf, np.inf, (2,), np.float32)
        self.observation_space = spaces.Dict({**env.observation_space.spaces, "desired_goal": box})
        self.finals: list[dict[str, np.ndarray]] = []

    def observation(self, obs):
        return {**obs, "desired_goal": (3 * obs["desired_goal"] + 5).astype(np.float32)}

    def step(self, action):
        obs, reward, terminated, truncated, info = super().step(action)
        if terminated or truncated:
            self.finals.append(copy.deepcopy(obs))
        return obs, reward, terminated, truncated, info


def test_train_samples_through_the_models_vec_normalize_and_stores_raw_terminal_states():
    env = VecNormalize(DummyVecEnv([lambda: ShiftedGoals(make_point_env())]), norm_reward=False)
    model = ContrastiveRL("MultiInputPolicy", env, **FAST)
    model._setup_learn(0)
    buffer = model.replay_buffer
    calls = []
    sample = buffer.sample

    def spy(batch_size, env=None, **kwargs):
        calls.append((np.random.get_state(), copy.deepcopy(env.obs_rms) if env is not None else None, kwargs))
        return sample(batch_size, env=env, **kwargs)

    buffer.sample = spy
    model.learn(400)
    assert calls and all(rms is not None for _, rms, _ in calls), "train() passes the model's VecNormalize to sample()"

    state, rms, kwargs = calls[-1]
    np.random.set_state(state)
    normalised = sample(FAST["batch_size"], env=env, **kwargs)
    np.random.set_state(state)
    raw = sample(FAST["batch_size"], **kwargs)
    epsilon, clip = env.epsilon, env.clip_obs
    # The goals (achieved goals of future states) are on the commanded goal's scale, as predict() sees it.
    goal_rms = rms["desired_goal"]
    expected = np.clip((raw.goals.numpy() - goal_rms.mean) / np.sqrt(goal_rms.var + epsilon), -clip, clip)
    np.testing.assert_allclose(normalised.goals.numpy(), expected, rtol=1e-5, atol=1e-6)
    assert np.abs(goal_rms.mean - rms["achieved_goal"].mean).min() > 2, "the two statistics differ: the test can tell"
    state_rms = rms["observation"]
    expected = np.clip(
        (raw.observations["observation"].numpy() - state_rms.mean) / np.sqrt(state_rms.var + epsilon), -clip, clip
    )
    np.testing.assert_allclose(normalised.observations["observation"].numpy(), expected, rtol=1e-5, atol=1e-6)

    # Each finished episode's last row is the raw terminal observation the env returned, not a normalised one.
    finals = env.venv.envs[0].finals
    rows = np.arange(buffer.buffer_size)
    last_rows = rows[(buffer.episode_length[:, 0] > 0) & ((rows - buffer.episode_start[:, 0]) == buffer.episode_length[:, 0])]
    assert len(last_rows) == len(finals) == model.num_timesteps // 20
    for key in ("observation", "desired_goal"):
        stored = buffer.get_observations(key, last_rows, 0)
        np.testing.assert_allclose(stored, np.stack([final[key] for final in finals]), rtol=1e-5, atol=1e-5)


def test_grouped_batches_reach_the_buffer_and_survive_save_load(tmp_path):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **FAST, transitions_per_episode=4, seed=0)
    model._setup_learn(0)
    asked = []
    sample = model.replay_buffer.sample

    def spy(batch_size, env=None, **kwargs):
        asked.append(kwargs["transitions_per_episode"])
        return sample(batch_size, env=env, **kwargs)

    model.replay_buffer.sample = spy
    model.learn(400)
    assert asked and set(asked) == {4}, "every update's batch is drawn in groups of 4 transitions of an episode"
    model.save(tmp_path / "model.zip")
    assert ContrastiveRL.load(tmp_path / "model.zip").transitions_per_episode == 4


def parameters(module: th.nn.Module) -> list[th.Tensor]:
    return [parameter.detach().clone() for parameter in module.parameters()]


def unchanged(before: list[th.Tensor], module: th.nn.Module) -> bool:
    return all(th.equal(a, b) for a, b in zip(before, module.parameters(), strict=True))


@pytest.fixture
def filled_model() -> ContrastiveRL:
    """A model whose buffer holds episodes and whose optimisers have not stepped (no momentum)."""
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "learning_starts": 1_000}, ent_coef="auto", seed=0)
    model.learn(200)
    assert model._n_updates == 0 and model.replay_buffer.n_transitions == 200
    assert not {id(p) for p in model.actor.parameters()} & {id(p) for p in model.critic.parameters()}
    return model


@pytest.mark.parametrize("kept", ["actor", "critic"])
def test_each_optimiser_moves_only_its_own_network(filled_model, kept):
    """With the other optimiser's step removed, one update moves the kept network and leaves the other as it was."""
    model = filled_model
    moved, still = (model.actor, model.critic) if kept == "actor" else (model.critic, model.actor)
    before_moved, before_still = parameters(moved), parameters(still)
    still.optimizer.step = lambda *args, **kwargs: None
    model.train(gradient_steps=1, batch_size=32)
    assert unchanged(before_still, still) and not unchanged(before_moved, moved)


def test_the_actor_loss_sends_no_gradient_into_the_critic(filled_model, monkeypatch):
    """With the critic loss at 0 (and fresh Adam moments), a critic that moves could only be moved by the actor loss."""
    model = filled_model
    monkeypatch.setattr(losses_module, "nce_loss", lambda logits: 0.0 * logits.sum())
    critic = parameters(model.critic)
    model.train(gradient_steps=1, batch_size=32)
    assert unchanged(critic, model.critic)
    assert all(p.grad is None or not p.grad.any() for p in model.critic.parameters())
