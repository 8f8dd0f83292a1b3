"""Image updates encode each distinct image once: reusing features changes no number, and halves the CNN work."""

import gymnasium as gym
import numpy as np
import pytest
import torch as th
from torch import nn
from torch.utils.flop_counter import FlopCounterMode

from sb3_contrastive import ContrastiveRL

ENV_ID = "sb3_contrastive/PointSpiral11x11Image-v0"


def image_model(**policy_kwargs) -> ContrastiveRL:
    model = ContrastiveRL(
        "MultiInputPolicy",
        gym.make(ENV_ID),
        learning_starts=10**9,  # random actions only: the buffer fills, nothing trains
        batch_size=16,
        buffer_size=2_000,
        policy_kwargs=dict(net_arch=[32, 32], repr_dim=8, **policy_kwargs),
        seed=0,
        device="cpu",
    )
    return model.learn(300)


def test_actor_features_of_repeated_rows_are_those_of_each_row_alone():
    model = image_model(actor_encoder="own")
    th.manual_seed(0)
    data = model.replay_buffer.sample(16)
    states = model.policy.state(data.observations)
    rows, goal_index, _ = model._actor_batch(16, data.goals.device)  # the doubled batch: 32 rows, 16 distinct images
    assert len(rows) == 32
    state_features = model.critic.state_features(states)
    goal_features = model.critic.goal_features({"desired_goal": data.goals})
    reused = model.policy.actor_features(states, data.goals, rows, goal_index, state_features, goal_features)
    actor_params = list(model.actor.parameters())
    weights = th.randn_like(reused)
    reused_grads = th.autograd.grad((reused * weights).sum(), actor_params, allow_unused=True)
    # Before: every row of the actor loss through the actor's extractor, repeated images and all.
    actor_input = model.policy.actor_input({key: value[rows] for key, value in states.items()}, data.goals[goal_index])
    each_row = model.actor.extract_features(actor_input, model.actor.features_extractor)
    each_row_grads = th.autograd.grad((each_row * weights).sum(), actor_params, allow_unused=True)
    th.testing.assert_close(reused, each_row, rtol=1e-5, atol=1e-6)
    assert sum(g is not None for g in reused_grads) > 0
    for got, expected in zip(reused_grads, each_row_grads, strict=True):
        assert (got is None) == (expected is None)
        if got is not None:  # float32 sums in another order: equal to 1e-4 of the gradient's scale
            assert (got - expected).abs().max() <= 1e-4 * expected.abs().max()


def gradient_step_flops(model: ContrastiveRL) -> int:
    with FlopCounterMode(display=False) as counter:
        model.train(gradient_steps=1, batch_size=16)
    return counter.get_total_flops()


@pytest.mark.slow
def test_actor_reading_the_critics_encoders_trains_only_through_the_critic():
    own, shared = image_model(actor_encoder="own"), image_model(actor_encoder="critic")
    assert not any(isinstance(m, nn.Conv2d) for m in shared.actor.modules()), "no CNN of its own"
    assert sum(isinstance(m, nn.Conv2d) for m in own.actor.modules()) == 6  # two Nature CNNs (observation, goal)
    # The actor's optimiser holds no encoder weight, and its loss moves none of the critic's.
    encoder_ids = {id(p) for p in shared.critic.phi_extractor.parameters()}
    assert not encoder_ids & {id(p) for group in shared.actor.optimizer.param_groups for p in group["params"]}
    # One gradient step: each distinct image through the critic's 2 CNNs, not also the actor's 2 (both reuse features).
    ratio = gradient_step_flops(shared) / gradient_step_flops(own)
    assert ratio < 0.55, ratio
    before = [p.detach().clone() for p in shared.critic.phi_extractor.parameters()]
    shared.critic.optimizer.zero_grad()
    shared.train(gradient_steps=2, batch_size=16)
    assert any(not th.equal(b, p) for b, p in zip(before, shared.critic.phi_extractor.parameters(), strict=True))
    obs, _ = gym.make(ENV_ID).reset(seed=0)
    action, _ = shared.predict(obs, deterministic=True)
    assert action.shape == (2,) and np.all(np.abs(action) <= 1)
    shared.save("/tmp/_shared_actor_encoder")
    loaded = ContrastiveRL.load("/tmp/_shared_actor_encoder")
    assert loaded.policy.actor_encoder == "critic"
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], action, rtol=1e-5)


@pytest.mark.parametrize(
    "env_id, loss, encoder",
    [
        (ENV_ID, "nce", "critic"),
        # TD InfoNCE's phi mixes the state's features with the commanded goal; the image density's psi reads the
        # goal image itself: the actor keeps its own CNNs.
        (ENV_ID, "td_infonce", "own"),
        (ENV_ID, "model_based", "own"),
        ("sb3_contrastive/PointReach-v0", "nce", "own"),  # vector states: no encoder to share
    ],
)
def test_the_default_actor_reads_the_critics_encoders_where_there_are_images(env_id: str, loss: str, encoder: str):
    model = ContrastiveRL("MultiInputPolicy", gym.make(env_id), loss=loss, buffer_size=100, device="cpu")
    assert model.policy.actor_encoder == encoder
    assert any(isinstance(m, nn.Conv2d) for m in model.actor.modules()) == (env_id == ENV_ID and encoder == "own")
