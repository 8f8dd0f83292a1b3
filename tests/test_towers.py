"""Tower options: layer norm, deep residual towers, normalised or squashed representations."""

import pytest
import torch as th
from torch import nn

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.common.towers import ResidualBlock, create_tower
from tests.conftest import FAST, make_point_env


def test_plain_tower_is_the_papers_mlp():
    tower = create_tower(5, 3, [8, 8])
    assert [type(m) for m in tower] == [nn.Linear, nn.ReLU, nn.Linear, nn.ReLU, nn.Linear]


def test_residual_tower_depth_and_skip():
    tower = create_tower(5, 3, [16] * 9, activation_fn=nn.SiLU, layer_norm=True, residual_block_size=4)
    blocks = [m for m in tower if isinstance(m, ResidualBlock)]
    linears = [m for m in tower.modules() if isinstance(m, nn.Linear)]
    assert len(blocks) == 2 and len(linears) == 9 + 1
    assert sum(isinstance(m, nn.LayerNorm) for m in tower.modules()) == 9
    # A block whose inner layers output zero is the identity: the skip connection.
    block = blocks[0]
    for module in block.net:
        if isinstance(module, nn.LayerNorm):
            nn.init.zeros_(module.weight)
            nn.init.zeros_(module.bias)
    x = th.randn(4, 16)
    assert th.allclose(block(x), x + block.net(x)) and th.allclose(block(x), x + nn.SiLU()(th.zeros(4, 16)))


def test_residual_tower_rejects_uneven_widths():
    with pytest.raises(ValueError, match="one width"):
        create_tower(5, 3, [16, 32, 32], residual_block_size=2)


def test_representation_options():
    model = ContrastiveRL(
        "MultiInputPolicy", make_point_env(), **{**FAST, "policy_kwargs": dict(net_arch=[16], repr_dim=4, normalize_repr=True)}
    )
    goals = {"desired_goal": th.rand(7, 2)}
    assert th.allclose(model.critic.psi(goals).norm(dim=-1), th.ones(1, 7), atol=1e-5)
    model = ContrastiveRL(
        "MultiInputPolicy",
        make_point_env(),
        **{**FAST, "policy_kwargs": dict(net_arch=[16], repr_dim=4, repr_activation_fn=nn.Tanh)},
    )
    assert model.critic.psi({"desired_goal": 100 * th.randn(7, 2)}).abs().max() <= 1.0


def test_deep_residual_towers_train_save_and_load(tmp_path):
    kwargs = dict(net_arch=[32] * 17, layer_norm=True, residual_block_size=4, activation_fn=nn.SiLU, repr_dim=8)
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "policy_kwargs": kwargs}).learn(300)
    assert model._n_updates > 0
    depth = sum(isinstance(m, nn.Linear) for m in model.critic.phi_heads[0].modules())
    assert depth == 18 and sum(isinstance(m, ResidualBlock) for m in model.actor.latent_pi) == 4
    model.save(tmp_path / "deep")
    loaded = ContrastiveRL.load(tmp_path / "deep")
    for a, b in zip(model.policy.state_dict().values(), loaded.policy.state_dict().values(), strict=True):
        assert th.equal(a, b)
