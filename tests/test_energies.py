"""Critic energies against hand-computed values, and every energy trains (the cosine temperature too)."""

import math

import numpy as np
import pytest
import torch as th

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.crl.energies import ENERGIES, energy
from tests.conftest import FAST, make_point_env

PHI = th.tensor([[[1.0, 0.0], [3.0, 4.0]]])
PSI = th.tensor([[[0.0, 2.0], [3.0, 0.0]]])


@pytest.mark.parametrize(
    ("kind", "expected"),
    [
        ("dot", [[0.0, 3.0], [8.0, 9.0]]),
        ("l2_squared", [[-5.0, -4.0], [-13.0, -16.0]]),
        ("l2", [[-math.sqrt(5), -2.0], [-math.sqrt(13), -4.0]]),
        ("cosine", [[0.0 / 0.5, 1.0 / 0.5], [0.8 / 0.5, 0.6 / 0.5]]),
    ],
)
def test_energy_values(kind, expected):
    log_temperature = th.tensor(math.log(0.5))
    matrix = energy(PHI, PSI, kind, log_temperature)
    np.testing.assert_allclose(matrix[0].numpy(), expected, rtol=1e-5, atol=1e-6)
    pairs = energy(PHI, PSI, kind, log_temperature, pairwise=False)
    np.testing.assert_allclose(pairs[0].numpy(), np.diag(expected), rtol=1e-5, atol=1e-6)


def test_l2_gradient_is_finite_at_zero_distance():
    phi = PHI.clone().requires_grad_(True)
    energy(phi, PHI.clone(), "l2", pairwise=False).sum().backward()
    assert th.isfinite(phi.grad).all()


def goal_accuracy(model: ContrastiveRL) -> float:
    """Share of 256 transitions whose own future goal gets the largest logit among 256 goals (chance: 1/256)."""
    np.random.seed(0)
    batch = model.replay_buffer.sample(256)
    with th.no_grad():
        logits = model.critic(batch.observations, batch.actions, {"desired_goal": batch.goals})
    return (logits.argmax(-1) == th.arange(256)).float().mean().item()


@pytest.mark.parametrize("kind", ENERGIES)
def test_every_energy_trains(kind, tmp_path):
    model = ContrastiveRL(
        "MultiInputPolicy",
        make_point_env(),
        learning_starts=10**9,
        batch_size=64,
        learning_rate=1e-3,
        policy_kwargs=dict(net_arch=[64, 64], repr_dim=16, energy=kind),
        seed=0,
        device="cpu",
    )
    model.learn(2_000)  # random actions fill the buffer
    before = goal_accuracy(model)
    model.train(gradient_steps=1_000, batch_size=64)
    # Seen: 0.14 (dot) to 0.25 (l2) after training, from ~0 (chance 0.004).
    assert before < 0.02 and goal_accuracy(model) > 0.08
    if kind == "cosine":
        assert model.critic.log_temperature.item() != pytest.approx(math.log(0.1)), "the temperature is learned"
        model.save(tmp_path / "cosine")
        loaded = ContrastiveRL.load(tmp_path / "cosine")
        assert th.equal(loaded.critic.log_temperature, model.critic.log_temperature)
    else:
        assert model.critic.log_temperature is None


def test_unknown_energy_is_a_clear_error():
    with pytest.raises(ValueError, match="Unknown energy"):
        ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "policy_kwargs": dict(energy="manhattan")})
