"""Representation analyses: linear probe, critic features (ours and SAC's), t-SNE, tower transfer."""

import json

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from stable_baselines3 import SAC, HerReplayBuffer

from benchmarks.analysis import write_table
from sb3_contrastive import ContrastiveRL
from sb3_contrastive.crl.analysis import (
    critic_features,
    gradient_similarity,
    linear_probe,
    transfer_representations,
    tsne_embedding,
)
from tests.conftest import FAST, make_point_env


def maze_observations(n: int = 64) -> dict[str, np.ndarray]:
    env = gym.make("sb3_contrastive/PointNineRooms-v0")
    obs = [env.reset(seed=seed)[0] for seed in range(n)]
    return {key: np.stack([o[key] for o in obs]) for key in obs[0]}


def test_linear_probe_scores_linear_targets_and_rejects_noise():
    rng = np.random.default_rng(0)
    features = rng.normal(size=(400, 8))
    linear = features @ rng.normal(size=8) + 3.0
    assert linear_probe(features, linear + 0.01 * rng.normal(size=400))["r2"] > 0.99
    assert linear_probe(features, rng.normal(size=400))["r2"] < 0.1


def test_critic_features_of_contrastive_rl_and_of_sac():
    obs = maze_observations()
    env = gym.make("sb3_contrastive/PointNineRooms-v0")
    crl = ContrastiveRL("MultiInputPolicy", env, **FAST)
    features = critic_features(crl, obs)
    assert features.shape == (64, 3 * 8)
    # The last block is phi * psi: its sum is the critic's logit.
    with th.no_grad():
        logits = crl.critic.logits(
            crl.critic.phi(obs_as_tensors(obs), th.zeros(64, 2)),
            crl.critic.psi({"desired_goal": th.as_tensor(obs["desired_goal"])}),
            pairwise=False,
        )[0]
    np.testing.assert_allclose(features[:, 16:].sum(1), logits.numpy(), rtol=1e-4, atol=1e-5)
    sac = SAC(
        "MultiInputPolicy", env, replay_buffer_class=HerReplayBuffer, buffer_size=1_000, policy_kwargs=dict(net_arch=[32, 16])
    )
    assert critic_features(sac, obs).shape == (64, 16)


def obs_as_tensors(obs: dict[str, np.ndarray]) -> dict[str, th.Tensor]:
    return {key: th.as_tensor(value) for key, value in obs.items()}


def test_tsne_embedding_shape():
    pytest.importorskip("sklearn")
    features = np.random.default_rng(0).normal(size=(40, 6))
    assert tsne_embedding(features, perplexity=10).shape == (40, 2)


def test_transfer_representations(tmp_path):
    source = ContrastiveRL("MultiInputPolicy", make_point_env(), seed=1, **FAST).learn(300)
    source.save(tmp_path / "source")
    target = ContrastiveRL(
        "MultiInputPolicy",
        make_point_env(),
        seed=2,
        loss="nce+c_learning",
        **{**FAST, "policy_kwargs": {**FAST["policy_kwargs"], "n_critics": 1}},
    )
    obs = {key: th.rand(5, 2) for key in ("observation", "desired_goal")}
    actions = th.rand(5, 2)
    transfer_representations(target, tmp_path / "source", towers=("phi",))
    assert th.equal(target.critic.phi(obs, actions), source.critic.phi(obs, actions))
    assert th.equal(target.critic_target.phi(obs, actions), source.critic.phi(obs, actions))
    assert not th.equal(target.critic.psi(obs), source.critic.psi(obs)), "psi was not asked for"
    transfer_representations(target, source)
    assert th.equal(target.critic.psi(obs), source.critic.psi(obs))
    wider = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "policy_kwargs": dict(net_arch=[64], repr_dim=8)})
    with pytest.raises(ValueError, match="does not fit"):
        transfer_representations(wider, source)


@pytest.mark.parametrize("with_respect_to", ["state", "goal"])
def test_gradient_similarity_is_the_cosine_of_the_critics_finite_difference_gradients(point_env, with_respect_to):
    model = ContrastiveRL("MultiInputPolicy", point_env, **FAST)
    rng = np.random.default_rng(0)
    states, goals = rng.uniform(-1, 1, (6, 2)).astype(np.float32), rng.uniform(-1, 1, (6, 2)).astype(np.float32)
    observations = {"observation": states, "achieved_goal": states, "desired_goal": goals}
    similarity = gradient_similarity(model, observations, None, with_respect_to)

    def critic(state: np.ndarray, goal: np.ndarray) -> float:
        with th.no_grad():
            obs = {"observation": th.as_tensor(state[None])}
            return model.critic(obs, th.zeros(1, 2), {"desired_goal": th.as_tensor(goal[None])})[0, 0, 0].item()

    def finite_difference(state: np.ndarray, goal: np.ndarray, h: float = 1e-3) -> np.ndarray:
        steps = np.eye(2, dtype=np.float32) * h
        if with_respect_to == "state":
            return np.array([critic(state + e, goal) - critic(state - e, goal) for e in steps]) / (2 * h)
        return np.array([critic(state, goal + e) - critic(state, goal - e) for e in steps]) / (2 * h)

    # "state": at the first state, every goal; "goal": at the first goal, every state.
    pairs = [(states[0], goal) for goal in goals] if with_respect_to == "state" else [(state, goals[0]) for state in states]
    gradients = np.array([finite_difference(state, goal) for state, goal in pairs])
    unit = gradients / np.linalg.norm(gradients, axis=1, keepdims=True)
    assert np.allclose(similarity, unit @ unit.T, atol=2e-2)
    assert np.allclose(np.diag(similarity), 1.0, atol=1e-5) and np.allclose(similarity, similarity.T)


def test_analysis_table_gives_each_seed_and_the_mean_over_seeds(tmp_path):
    for seed, (r2, similarity) in enumerate([(0.5, 0.2), (0.9, 0.6)]):
        (tmp_path / f"seed_{seed}").mkdir()
        run = {
            "env": "sb3_contrastive/PointNineRooms-v0",
            "steps": 100,
            "seed": seed,
            "linear_probe": {"ContrastiveRL": {"r2": r2, "mse": 1.0}},
            "gradient_similarity_mean_off_diagonal": {"ContrastiveRL, d f / d goal": similarity},
        }
        (tmp_path / f"seed_{seed}" / "analysis.json").write_text(json.dumps(run))
    table = write_table(tmp_path)
    assert (tmp_path / "table.md").read_text() == table
    assert "| seed 0 | seed 1 | mean |" in table
    assert "| linear probe R^2: ContrastiveRL | 0.500 | 0.900 | 0.700 |" in table
    assert "| gradient similarity: ContrastiveRL, d f / d goal | 0.200 | 0.600 | 0.400 |" in table
    with pytest.raises(FileNotFoundError, match="No seed_"):
        write_table(tmp_path / "seed_0")
