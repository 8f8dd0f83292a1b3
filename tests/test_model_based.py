"""The paper's model-based baseline: a mixture density of the future goal as the critic (``loss="model_based"``)."""

import numpy as np
import pytest
import torch as th
from gymnasium import spaces
from gymnasium.wrappers import TimeLimit

from sb3_contrastive import ContrastiveRL
from sb3_contrastive.crl.decoders import ImageDecoder
from sb3_contrastive.crl.density import DENSITY_COMPONENTS, FutureImageModel, FutureStateModel
from tests.conftest import FAST, make_point_env
from tests.goal_envs import ImageRingEnv

# A decoder of the paper's shape at a few channels, so that the tests run in seconds.
SMALL_DECODER = (32, 16, 8, 4)


def mixture_log_density(weight_logits: np.ndarray, means: np.ndarray, stds: np.ndarray, goal: np.ndarray) -> float:
    """``log sum_k w_k prod_d N(goal_d; mean_kd, std_kd)``, written out"""
    weights = np.exp(weight_logits) / np.exp(weight_logits).sum()
    gaussians = np.exp(-0.5 * ((goal - means) / stds) ** 2) / (np.sqrt(2 * np.pi) * stds)
    return float(np.log((weights * gaussians.prod(-1)).sum()))


def test_log_density_is_the_mixture_of_its_parameters():
    """Every logit ``L[n, i, j]`` is row i's mixture at goal j; the diagonal form gives the same numbers."""
    goal_space = spaces.Dict({"desired_goal": spaces.Box(-1, 1, shape=(3,))})
    state_space = spaces.Dict({"observation": spaces.Box(-1, 1, shape=(4,))})
    critic = FutureStateModel(state_space, spaces.Box(-1, 1, shape=(2,)), goal_space, [16], n_components=4, n_critics=2)
    generator = th.Generator().manual_seed(0)
    phi = critic.phi({"observation": th.randn(5, 4, generator=generator)}, th.rand(5, 2, generator=generator) * 2 - 1)
    goals = th.randn(5, 3, generator=generator)
    psi = critic.psi({"desired_goal": goals})
    assert phi.shape == (2, 5, 4 * (1 + 2 * 3)) and psi.shape == (2, 5, 3)
    logits = critic.logits(phi, psi).detach().numpy()
    th.testing.assert_close(critic.logits(phi, psi, pairwise=False), th.as_tensor(logits).diagonal(dim1=1, dim2=2))
    stds = critic.density(phi).component_distribution.base_dist.scale.detach().numpy()
    assert (stds >= critic.min_std).all() and (stds <= np.exp(2)).all()
    params = phi.detach().numpy()
    for n in range(2):
        for i in range(5):
            weight_logits, means = params[n, i, :4], params[n, i, 4:16].reshape(4, 3)
            for j in range(5):
                expected = mixture_log_density(weight_logits, means, stds[n, i], goals[j].numpy())
                np.testing.assert_allclose(logits[n, i, j], expected, rtol=1e-4, atol=1e-4)


def test_model_based_zip_keeps_its_density_critic(tmp_path):
    settings = {**FAST, "policy_kwargs": {"net_arch": [32, 32]}}  # the density sizes its own output: no repr_dim
    model = ContrastiveRL("MultiInputPolicy", make_point_env(), loss="model_based", seed=0, **settings).learn(300)
    assert isinstance(model.critic, FutureStateModel) and model.critic.n_components == DENSITY_COMPONENTS
    obs = {key: th.as_tensor(value)[None] for key, value in make_point_env().reset(seed=0)[0].items()}
    actions = th.zeros(1, 2)
    model.save(tmp_path / "model_based")
    loaded = ContrastiveRL.load(tmp_path / "model_based")
    assert isinstance(loaded.critic, FutureStateModel) and loaded.policy.density_min_std == model.policy.density_min_std
    before = model.critic.logits(model.critic.phi(obs, actions), model.critic.psi(obs))
    th.testing.assert_close(loaded.critic.logits(loaded.critic.phi(obs, actions), loaded.critic.psi(obs)), before)


def test_model_based_settings_are_checked():
    with pytest.raises(ValueError, match="loss='model_based'"):
        ContrastiveRL("MultiInputPolicy", make_point_env(), **{**FAST, "policy_kwargs": {"density_components": 3}})
    with pytest.raises(ValueError, match="density_components must be >= 1"):
        ContrastiveRL(
            "MultiInputPolicy", make_point_env(), loss="model_based", **{**FAST, "policy_kwargs": {"density_components": 0}}
        )
    image_goals = spaces.Dict({"desired_goal": spaces.Box(0, 255, shape=(8, 8, 3), dtype=np.uint8)})
    with pytest.raises(ValueError, match="image goals"):
        FutureStateModel(
            spaces.Dict({"observation": spaces.Box(-1, 1, shape=(4,))}), spaces.Box(-1, 1, shape=(2,)), image_goals, [8]
        )


def test_image_log_density_is_a_gaussian_per_pixel_around_the_drawn_image():
    """``L[n, i, j] = sum_p log N(g_jp; mean_ip, std_n)``, with row i's decoded image as the mean; both forms agree."""
    goal_space = spaces.Dict({"desired_goal": spaces.Box(0, 255, shape=(3, 64, 64), dtype=np.uint8)})
    state_space = spaces.Dict({"observation": spaces.Box(-1, 1, shape=(4,))})
    critic = FutureImageModel(
        state_space, spaces.Box(-1, 1, shape=(2,)), goal_space, [16], repr_dim=8, decoder_channels=SMALL_DECODER, n_critics=2
    )
    generator = th.Generator().manual_seed(0)
    phi = critic.phi({"observation": th.randn(4, 4, generator=generator)}, th.rand(4, 2, generator=generator) * 2 - 1)
    goals = th.randint(0, 256, (4, 3, 64, 64), generator=generator, dtype=th.uint8)
    psi = critic.psi({"desired_goal": goals})
    assert phi.shape == (2, 4, 8) and psi.shape == (2, 4, 3 * 64 * 64) and psi.max() <= 1.0
    logits = critic.logits(phi, psi).detach().numpy()
    # Both forms sum 3 x 64 x 64 float32 terms, the pairwise one after expanding the square: rounding leaves each sum
    # off by about sqrt(n) float32 epsilons of its size (a wrong term would be off by a whole pixel's share or more).
    diagonal = th.as_tensor(logits).diagonal(dim1=1, dim2=2)
    rtol = 4 * np.sqrt(3 * 64 * 64) * np.finfo(np.float32).eps
    th.testing.assert_close(critic.logits(phi, psi, pairwise=False), diagonal, rtol=rtol, atol=0)
    means = critic.mean_goal(phi).detach().numpy()
    assert means.shape == (2, 4, 3, 64, 64) and 0 <= means.min() and means.max() <= 1
    stds = critic.log_std().exp().detach().numpy()
    assert ((critic.min_std <= stds) & (stds <= np.exp(2))).all()
    pixels = goals.numpy().reshape(4, -1) / 255.0
    for n in range(2):
        for i in range(4):
            for j in range(4):
                gaussians = -0.5 * ((pixels[j] - means[n, i].ravel()) / stds[n]) ** 2 - np.log(np.sqrt(2 * np.pi) * stds[n])
                np.testing.assert_allclose(logits[n, i, j], gaussians.sum(), rtol=1e-4)


def test_decoder_draws_64x64_images_and_its_first_layer_is_the_transposed_convolution():
    decoder = ImageDecoder(8, 3, SMALL_DECODER)
    latent = th.randn(2, 5, 8)
    images = decoder(latent)
    assert images.shape == (2, 5, 3, 64, 64)
    # The matrix product on the 1x1 map gives the numbers of the transposed convolution it stands for.
    by_convolution = decoder.deconv(decoder.dense(latent.reshape(10, 8))[:, :, None, None])
    th.testing.assert_close(images.reshape(10, 3, 64, 64), by_convolution)
    with pytest.raises(ValueError, match="4 numbers"):
        ImageDecoder(8, 3, (16, 8))


def test_model_based_takes_the_image_model_for_image_goals_and_its_zip_keeps_it(tmp_path):
    policy_kwargs = {"decoder_channels": SMALL_DECODER, "net_arch": [32]}
    env = TimeLimit(ImageRingEnv(), 20)
    model = ContrastiveRL("MultiInputPolicy", env, loss="model_based", seed=0, **{**FAST, "policy_kwargs": policy_kwargs})
    model.learn(300)
    assert isinstance(model.critic, FutureImageModel) and model.critic.decoder_channels == SMALL_DECODER
    obs = model.env.reset()
    obs = {key: th.as_tensor(value) for key, value in obs.items()}
    actions = th.zeros(1, 1)
    before = model.critic.logits(model.critic.phi(obs, actions), model.critic.psi(obs))
    model.save(tmp_path / "model_based_images")
    loaded = ContrastiveRL.load(tmp_path / "model_based_images")
    assert isinstance(loaded.critic, FutureImageModel) and loaded.policy.decoder_channels == SMALL_DECODER
    th.testing.assert_close(loaded.critic.logits(loaded.critic.phi(obs, actions), loaded.critic.psi(obs)), before)


def test_image_model_settings_are_checked():
    state_space = spaces.Dict({"observation": spaces.Box(-1, 1, shape=(4,))})
    for shape in [(3, 32, 32), (64, 64, 3)]:  # another size; channels last (SB3 transposes before the policy)
        goal_space = spaces.Dict({"desired_goal": spaces.Box(0, 255, shape=shape, dtype=np.uint8)})
        with pytest.raises(ValueError, match="64x64"):
            FutureImageModel(state_space, spaces.Box(-1, 1, shape=(2,)), goal_space, [8])
