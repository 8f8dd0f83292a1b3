"""The details of the paper's code, as options: initial weights, the actor's std, the doubled actor batch."""

import json
import zipfile

import numpy as np
import pytest
import torch as th
from torch import nn

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.policies import POLICY_DEFAULTS
from tests.conftest import FAST, make_point_env
from tests.test_save_load import observations


def linear_layers(module: nn.Module) -> list[nn.Linear]:
    return [layer for layer in module.modules() if isinstance(layer, nn.Linear)]


def make_model(**policy_kwargs) -> ContrastiveRL:
    kwargs = {**FAST, "policy_kwargs": dict(net_arch=[256, 256], repr_dim=64, **policy_kwargs)}
    return ContrastiveRL("MultiInputPolicy", make_point_env(), seed=0, **kwargs)


def test_reference_init_statistics_per_layer():
    policy = make_model(weight_init="reference").policy
    critic_layers = [layer for heads in (policy.critic.phi_heads, policy.critic.psi_heads) for layer in linear_layers(heads)]
    actor_layers = [*linear_layers(policy.actor.latent_pi), policy.actor.mu, policy.actor.log_std]
    assert len(critic_layers) == 6 and len(actor_layers) == 4
    for layers, fan in ((critic_layers, "fan_avg"), (actor_layers, "fan_in")):
        for layer in layers:
            fan_out, fan_in = layer.weight.shape
            variance = 2.0 / (fan_in + fan_out) if fan == "fan_avg" else 1.0 / fan_in
            bound = np.sqrt(3 * variance)
            weights = layer.weight.detach().numpy()
            assert np.abs(weights).max() <= bound, "uniform on [-bound, bound]"
            assert np.abs(weights).max() > 0.95 * bound, "fills the range"
            np.testing.assert_allclose(weights.var(), variance, rtol=0.15)
            assert not layer.bias.detach().any(), "zero biases"
    # PyTorch's default (kaiming uniform with a = sqrt(5)) has variance 1 / (3 fan_in) and non-zero biases.
    torch_layer = linear_layers(make_model(weight_init="torch").policy.critic.phi_heads)[0]
    np.testing.assert_allclose(torch_layer.weight.detach().numpy().var(), 1 / (3 * torch_layer.weight.shape[1]), rtol=0.15)
    assert torch_layer.bias.detach().any()


@pytest.mark.parametrize("actor_std", ["softplus", "clamp"])
def test_actor_std_range_and_gradient_at_the_floor(actor_std):
    actor = make_model(actor_std=actor_std, actor_min_std=1e-3).policy.actor
    obs = {key: th.as_tensor(value) for key, value in observations(4).items()}
    obs = {key: obs[key] for key in actor.observation_space.spaces}
    with th.no_grad():
        actor.log_std.bias.fill_(-30.0)  # pre-activations far below the floor
    _, log_std, _ = actor.get_action_dist_params(obs)
    std = log_std.exp()
    np.testing.assert_allclose(std.detach().numpy(), 1e-3, rtol=1e-3)  # at the floor, not below it
    std.sum().backward()
    gradient = actor.log_std.bias.grad.abs().max().item()
    if actor_std == "softplus":
        assert gradient > 0, "softplus(x) + min_std still moves at the floor"
    else:
        assert gradient == 0, "exp(clamp(x)) has no gradient below the floor"
    with th.no_grad():
        actor.log_std.bias.fill_(30.0)
        _, log_std, _ = actor.get_action_dist_params(obs)
    # softplus grows without a cap (the squashing bounds the actions); the clamp stops at e^2.
    assert (log_std > 2.0 + 1e-4).all() if actor_std == "softplus" else th.allclose(log_std, th.tensor(2.0))


def test_unknown_options_are_refused():
    with pytest.raises(ValueError, match="actor_std"):
        make_model(actor_std="exp")
    with pytest.raises(ValueError, match="weight_init"):
        make_model(weight_init="xavier")


def test_doubled_actor_batch_holds_own_then_random_goals():
    model = ContrastiveRL(
        "MultiInputPolicy", make_point_env(), seed=0, double_actor_batch=True, random_goal_fraction=0.25, **FAST
    )
    batch = 8
    goals = th.randn(batch, 2)
    random_goals = goals.roll(1, dims=0)  # what the critic's TD terms and a goal-conditioned phi read
    rows, goal_index, weights = model._actor_batch(batch, goals.device)
    assert th.equal(rows, th.cat([th.arange(batch)] * 2)), "every state twice"
    assert th.equal(goals[goal_index[:batch]], goals), "first half: each row's own future goal"
    assert th.equal(goals[goal_index[batch:]], random_goals), "second half: the previous row's goal"
    assert th.equal(weights, th.tensor([0.75] * batch + [0.25] * batch))

    model.double_actor_batch = False  # one goal per row, random with probability random_goal_fraction
    rows, goal_index, weights = model._actor_batch(batch, goals.device)
    assert th.equal(rows, th.arange(batch)) and th.equal(weights, th.ones(batch))
    actor_goals = goals[goal_index]
    own = (actor_goals == goals).all(1)
    assert (own | (actor_goals == random_goals).all(1)).all()


def test_doubled_actor_batch_trains_the_actor_on_twice_the_rows():
    model = ContrastiveRL(
        "MultiInputPolicy", make_point_env(), seed=0, double_actor_batch=True, random_goal_fraction=0.5, **FAST
    ).learn(300)
    # The last action distribution the actor built is the actor loss's: 2 B rows.
    assert model.actor.action_dist.distribution.mean.shape == (2 * FAST["batch_size"], 2)


def _strip_policy_kwargs(path, keys: list[str]) -> None:
    """Rewrite a zip as one saved before ``keys`` existed: its policy_kwargs (plain JSON) lack them."""
    with zipfile.ZipFile(path) as archive:
        files = {name: archive.read(name) for name in archive.namelist()}
    data = json.loads(files["data"])
    assert set(keys) <= set(data["policy_kwargs"]), "a new zip records the options it was trained with"
    for key in keys:
        data["policy_kwargs"].pop(key)
    files["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in files.items():
            archive.writestr(name, content)


def test_new_zips_record_the_defaults_and_old_zips_load_with_what_they_were_trained_with(tmp_path):
    obs = observations()
    new = ContrastiveRL("MultiInputPolicy", make_point_env(), seed=0, **FAST)
    assert new.policy.actor.std_parameterization == POLICY_DEFAULTS["actor_std"] == "softplus"
    new.save(tmp_path / "new")
    assert ContrastiveRL.load(tmp_path / "new").policy.actor.std_parameterization == "softplus"

    # A model trained before the option existed had SAC's clamped std.
    old = ContrastiveRL(
        "MultiInputPolicy",
        make_point_env(),
        seed=0,
        **{**FAST, "policy_kwargs": {**FAST["policy_kwargs"], "actor_std": "clamp"}},
    ).learn(300)
    old.save(tmp_path / "old")
    _strip_policy_kwargs(tmp_path / "old.zip", ["actor_std"])
    loaded = ContrastiveRL.load(tmp_path / "old")
    assert loaded.policy.actor.std_parameterization == "clamp"
    obs_tensor = {key: th.as_tensor(value) for key, value in obs.items()}
    actor_obs = loaded.policy.actor_input(obs_tensor, obs_tensor["desired_goal"])
    np.testing.assert_allclose(
        loaded.actor.get_action_dist_params(actor_obs)[1].detach().numpy(),
        old.actor.get_action_dist_params(actor_obs)[1].detach().numpy(),
        rtol=1e-6,
    )
    np.testing.assert_allclose(loaded.predict(obs, deterministic=True)[0], old.predict(obs, deterministic=True)[0], rtol=1e-6)


@pytest.mark.parametrize("preset", ["PAPER_TABLE_2", "PAPER_CODE"])
def test_paper_settings_by_name_build_what_they_say(preset):
    from sb3_contrastive import crl

    settings = getattr(crl, preset)
    model = ContrastiveRL(
        "MultiInputPolicy", make_point_env(), **{**FAST, **settings, "policy_kwargs": settings.get("policy_kwargs")}
    )
    assert model.random_goal_fraction == settings["random_goal_fraction"] and model.ent_coef == 0.0
    assert model.double_actor_batch == settings["double_actor_batch"]
    expected_init = settings.get("policy_kwargs", {}).get("weight_init", "torch")
    assert model.policy.weight_init == expected_init and model.policy.actor.std_parameterization == "softplus"


def test_later_recipes_by_name_build_what_their_code_does(tmp_path):
    from sb3_contrastive.crl import JAXGCRL, STABLE_CRL

    jaxgcrl = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, **JAXGCRL})
    assert (jaxgcrl.loss, jaxgcrl.logsumexp_coef, jaxgcrl.random_goal_fraction) == ("cpc", 0.1, 0.0)
    assert jaxgcrl.target_entropy == -0.5 * 2 and jaxgcrl.log_ent_coef is not None, "alpha learned towards -0.5 dim(a)"
    assert jaxgcrl.policy.energy == "l2"
    assert any(isinstance(layer, th.nn.SiLU) for layer in jaxgcrl.critic.phi_heads.modules())

    stable = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, **STABLE_CRL})
    assert stable.policy.n_critics == 2 and stable.policy.repr_dim == 16
    for head in (*stable.critic.phi_heads, *stable.critic.psi_heads):
        linears = [layer for layer in head if isinstance(layer, th.nn.Linear)]
        assert [layer.out_features for layer in linears] == [1024] * 4 + [16]
        assert linears[-1].weight.abs().max() <= 1e-12 and not linears[-1].bias.any(), "the output layer starts near 0"
        assert linears[0].weight.abs().max() > 1e-3, "the hidden layers keep their initialisation"
        assert sum(isinstance(layer, th.nn.LayerNorm) for layer in head) == 4
    # A fresh critic's logits are ~0 for every pair: the classifier starts at 1/2 everywhere.
    obs = {key: th.as_tensor(value)[None] for key, value in make_point_env().reset(seed=0)[0].items()}
    assert stable.critic(obs, th.zeros(1, 2), obs).abs().max() < 1e-12

    stable.save(tmp_path / "stable")
    loaded = ContrastiveRL.load(tmp_path / "stable")
    assert loaded.policy.final_layer_init == 1e-12 and loaded.policy.layer_norm
    with pytest.raises(ValueError, match="target_entropy"):
        ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "ent_coef": "auto", "target_entropy": "half"})


def test_td_infonce_reads_the_goal_in_phi_and_its_zip_keeps_that(tmp_path):
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "loss": "td_infonce"})
    assert model.policy.goal_conditioned_critic and model.critic_target is not None
    assert set(model.critic.observation_space.spaces) == {"observation", "desired_goal"}
    obs = {key: th.as_tensor(value)[None] for key, value in make_point_env().reset(seed=0)[0].items()}
    other = {**obs, "desired_goal": -obs["desired_goal"]}
    actions = th.zeros(1, 2)
    assert not th.allclose(model.critic.phi(obs, actions), model.critic.phi(other, actions)), "phi reads the goal"
    model.learn(300)
    model.save(tmp_path / "td")
    loaded = ContrastiveRL.load(tmp_path / "td")
    assert loaded.policy.goal_conditioned_critic
    th.testing.assert_close(loaded.critic.phi(obs, actions), model.critic.phi(obs, actions))
    with pytest.raises(ValueError, match="td_infonce"):
        ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "policy_kwargs": {"goal_conditioned_critic": True}})


def test_td_infonce_preset_builds_what_its_code_sets(tmp_path):
    from sb3_contrastive.crl import TD_INFONCE

    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, **TD_INFONCE}).learn(300)
    assert (model.loss, model.random_goal_fraction, model.double_actor_batch, model.ent_coef) == (
        "td_infonce",
        1.0,
        False,
        0.0,
    )
    assert model.policy.normalize_repr and model.policy.n_critics == 2 and model.policy.goal_conditioned_critic
    obs = {key: th.as_tensor(value)[None] for key, value in make_point_env().reset(seed=0)[0].items()}
    phi, psi = model.critic.phi(obs, th.zeros(1, 2)), model.critic.psi(obs)
    assert phi.shape == psi.shape == (2, 1, 16)
    th.testing.assert_close(phi.norm(dim=-1), th.ones(2, 1))  # unit norm: cosine logits at temperature 1
    for head in model.critic.phi_heads:
        assert [layer.out_features for layer in linear_layers(head)] == [512] * 4 + [16]
    # Its actor learns at 5e-5, its critic at learning_rate, and a loaded zip goes on so.
    assert [g["lr"] for g in model.actor.optimizer.param_groups] == [5e-5]
    assert [g["lr"] for g in model.critic.optimizer.param_groups] == [3e-4]
    model.train(gradient_steps=1, batch_size=32)  # its scalars, before any dump clears them
    assert model.logger.name_to_value["train/actor_learning_rate"] == 5e-5
    model.save(tmp_path / "td_infonce")
    loaded = ContrastiveRL.load(tmp_path / "td_infonce", env=make_point_env()).learn(100, reset_num_timesteps=False)
    assert [g["lr"] for g in loaded.actor.optimizer.param_groups] == [5e-5]


def test_actor_learning_rate_follows_its_own_schedule():
    model = ContrastiveRL(
        "MultiInputPolicy", make_point_env(), **{**FAST, "learning_rate": 1e-3, "actor_learning_rate": lambda p: 1e-4 * p}
    )
    model.learn(300)
    progress = model._current_progress_remaining
    assert model.actor.optimizer.param_groups[0]["lr"] == pytest.approx(1e-4 * progress)
    assert model.critic.optimizer.param_groups[0]["lr"] == 1e-3
    # Without it, the actor learns at learning_rate, and no actor scalar is logged.
    default = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "learning_rate": 1e-3}).learn(300)
    default.train(gradient_steps=1, batch_size=32)
    assert default.actor.optimizer.param_groups[0]["lr"] == 1e-3
    assert "train/learning_rate" in default.logger.name_to_value
    assert "train/actor_learning_rate" not in default.logger.name_to_value
