"""The paper's model-based baseline: density models of the future goal in place of the contrastive critic."""

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import get_flattened_obs_dim, is_image_space, is_image_space_channels_first
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from stable_baselines3.sac.policies import LOG_STD_MAX
from torch import nn

from sb3_contrastive.common.precision import full_precision
from sb3_contrastive.crl.critics import ContrastiveCritic
from sb3_contrastive.crl.decoders import HA_SCHMIDHUBER_CHANNELS, IMAGE_SIZE, ImageDecoder

# Gaussians of the model-based baseline's mixture density (FutureStateModel) unless policy_kwargs say otherwise; the
# paper gives no density family, so this is ours. More components than modes fit faster: on the tests' 5-state
# chain, 5 components left a state uncovered for 2 seeds of 3 at the test's steps, 10 and 20 for none.
DENSITY_COMPONENTS = 10


def bounded_log_std(raw: th.Tensor, min_std: float) -> th.Tensor:
    """
    :param raw: Unbounded network outputs
    :param min_std: The smallest standard deviation
    :return: Log standard deviations in ``[log min_std, LOG_STD_MAX]``, a smooth squash so that the gradient never
        dies at either bound
    """
    log_min = float(np.log(min_std))
    return log_min + (LOG_STD_MAX - log_min) * th.sigmoid(raw)


class GoalItself(BaseFeaturesExtractor):
    """
    The goal itself, flattened (``preprocess_obs`` has scaled images to [0, 1]): what a density over the goal reads.

    :param goal_space: Dict space holding the single goal key
    """

    def __init__(self, goal_space: spaces.Dict):
        (goal,) = goal_space.spaces.values()
        super().__init__(goal_space, get_flattened_obs_dim(goal))

    def forward(self, goals: dict[str, th.Tensor]) -> th.Tensor:
        (goal,) = goals.values()
        return goal.flatten(1)


class GoalDensityModel(ContrastiveCritic):
    """
    The paper's model-based baseline (its section 5.1): a density model of the discounted future-goal distribution,
    fit by maximum likelihood to the buffer's future goals, whose log-density ``f(s, a, g) = log p(s_t+ = g | s, a)``
    is the critic that the actor maximises. ``phi(s, a)`` parametrises the density and ``psi(g)`` is the goal itself;
    subclasses give the density's family, in ``logits``.
    """

    def _make_psi_extractor(self) -> BaseFeaturesExtractor:
        return GoalItself(self.goal_space)

    def _make_psi_heads(self, repr_dim: int, net_arch: list[int], tower_kwargs: dict[str, Any]) -> nn.ModuleList:
        return nn.ModuleList()  # psi is the goal itself

    def psi_from_features(self, goal_features: th.Tensor) -> th.Tensor:
        """
        :param goal_features: Output of ``goal_features`` (the flattened goal)
        :return: ``(n_critics, B, goal_dim)``: the goal, once per critic
        """
        return goal_features.expand(self.n_critics, *goal_features.shape)


class FutureStateModel(GoalDensityModel):
    """
    The model-based baseline for vector goals. The paper names neither the density family nor its parameters. Here
    it is a mixture of ``n_components`` diagonal Gaussians over the goal vector, so that a multimodal future fits;
    ``phi(s, a)`` holds the mixture's parameters (``n_components * (1 + 2 * goal_dim)`` numbers: weight logits,
    means, log standard deviations). Its output grows with the goal's dimension, which is the paper's point about
    this baseline. Image goals have ``FutureImageModel``.

    :param observation_space: Dict space of the state keys that feed ``phi``
    :param action_space: Action space
    :param goal_space: Dict space holding the single goal key, a flat Box
    :param net_arch: Hidden layer sizes of each ``phi`` tower
    :param n_components: Gaussians in the mixture
    :param min_std: Smallest standard deviation of a component, in the goal's units (the largest is ``exp(2)``, as
        SAC's actor's). Goals that repeat exactly (a block at rest) would otherwise shrink it without end; the smaller it is
        against the distance between such goals, the slower the fit (on the tests' chain, one-hot goals 1.4 apart:
        3,500 gradient steps at 0.14, over 10,000 at 0.007)
    :param kwargs: The other arguments of ``ContrastiveCritic`` (the energy and representation options do not apply)
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        goal_space: spaces.Dict,
        net_arch: list[int],
        n_components: int = DENSITY_COMPONENTS,
        min_std: float = 0.01,
        **kwargs: Any,
    ):
        (goal,) = goal_space.spaces.values()
        if (
            not (isinstance(goal, spaces.Box) and len(goal.shape) == 1)
            or n_components < 1
            or not 0 < min_std < np.exp(LOG_STD_MAX)
        ):
            raise ValueError(
                f"The model-based critic of vector goals is a mixture of n_components >= 1 Gaussians of min_std in "
                f"(0, e^2), got n_components={n_components}, min_std={min_std} and a goal space {goal}: image goals "
                "take FutureImageModel."
            )
        super().__init__(
            observation_space, action_space, goal_space, net_arch, repr_dim=n_components * (1 + 2 * goal.shape[0]), **kwargs
        )
        self.n_components = n_components
        self.min_std = min_std
        self.goal_dim = goal.shape[0]

    def density(self, phi: th.Tensor) -> th.distributions.MixtureSameFamily:
        """
        :param phi: ``(..., n_components * (1 + 2 * goal_dim))`` mixture parameters
        :return: The mixture, of batch shape ``phi.shape[:-1]``
        """
        size = self.n_components * self.goal_dim
        logits, means, log_stds = phi.split([self.n_components, size, size], dim=-1)
        shape = (*phi.shape[:-1], self.n_components, self.goal_dim)
        log_stds = bounded_log_std(log_stds.reshape(shape), self.min_std)
        normal = th.distributions.Normal(means.reshape(shape), log_stds.exp(), validate_args=False)
        components = th.distributions.Independent(normal, 1, validate_args=False)
        weights = th.distributions.Categorical(logits=logits, validate_args=False)
        return th.distributions.MixtureSameFamily(weights, components, validate_args=False)

    def logits(self, phi: th.Tensor, psi: th.Tensor, pairwise: bool = True) -> th.Tensor:
        """
        :param phi: ``(n_critics, B, ...)`` mixture parameters of each row
        :param psi: ``(n_critics, B, goal_dim)`` goals
        :param pairwise: If True, every row's density at every goal; else row ``i`` at goal ``i`` only
        :return: ``(n_critics, B, B)`` log-densities ``L[n, i, j] = log p_n(g_j | s_i, a_i)``, or their diagonal
        """
        if pairwise:
            return self.density(phi.unsqueeze(2)).log_prob(psi.unsqueeze(1))
        return self.density(phi).log_prob(psi)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(n_components=self.n_components, min_std=self.min_std)
        return data


class FutureImageModel(GoalDensityModel):
    """
    The model-based baseline for image goals: ``phi(s, a)`` is a latent that Ha and Schmidhuber's decoder (the
    paper's Table 2) draws as the future image's pixel means, and the density is a Gaussian per pixel around them,
    of one learned standard deviation per critic. Its maximum likelihood fit draws the mean of the discounted future
    images and their mean squared error from it, so ``log p(g | s, a)`` is ``-|g - mean(s, a)|^2 / (2 std^2)`` up
    to a constant: a decoder that predicts the future image, as the paper's baseline does.

    :param observation_space: Dict space of the state keys that feed ``phi``
    :param action_space: Action space
    :param goal_space: Dict space holding the single goal key, a channels-first 64x64 image (SB3 transposes
        channels-last images before the policy sees them)
    :param net_arch: Hidden layer sizes of each ``phi`` tower
    :param repr_dim: Size of the latent ``phi(s, a)`` that the decoder reads (Ha and Schmidhuber's is 32)
    :param min_std: Smallest standard deviation of a pixel, in [0, 1] units (the largest is ``exp(2)``)
    :param decoder_channels: The decoder's dense width and first three channel counts (``ImageDecoder``)
    :param kwargs: The other arguments of ``ContrastiveCritic`` (the energy and representation options do not apply)
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        goal_space: spaces.Dict,
        net_arch: list[int],
        repr_dim: int = 64,
        min_std: float = 0.01,
        decoder_channels: Sequence[int] = HA_SCHMIDHUBER_CHANNELS,
        **kwargs: Any,
    ):
        (goal,) = goal_space.spaces.values()
        if (
            not (is_image_space(goal) and is_image_space_channels_first(goal))
            or goal.shape[1:] != (IMAGE_SIZE, IMAGE_SIZE)
            or not kwargs.get("normalize_images", True)
            or not 0 < min_std < np.exp(LOG_STD_MAX)
        ):
            raise ValueError(
                f"The model-based critic of image goals draws channels-first {IMAGE_SIZE}x{IMAGE_SIZE} images in [0, 1] "
                f"with a pixel std of min_std in (0, e^2), got a goal space {goal}, min_std={min_std} and "
                f"normalize_images={kwargs.get('normalize_images', True)}: render the goals at {IMAGE_SIZE}x{IMAGE_SIZE} "
                "and keep normalize_images=True."
            )
        super().__init__(observation_space, action_space, goal_space, net_arch, repr_dim=repr_dim, **kwargs)
        self.repr_dim = repr_dim
        self.min_std = min_std
        self.decoder_channels = tuple(decoder_channels)
        self.decoders = nn.ModuleList(
            ImageDecoder(repr_dim, goal.shape[0], self.decoder_channels) for _ in range(self.n_critics)
        )
        # Each critic's pixel std, before bounded_log_std (as FutureStateModel's components').
        self.raw_log_std = nn.Parameter(th.zeros(self.n_critics))

    def mean_goal(self, phi: th.Tensor) -> th.Tensor:
        """
        :param phi: ``(n_critics, B, repr_dim)`` latents
        :return: ``(n_critics, B, C, 64, 64)`` the future image's pixel means in [0, 1], by each critic
        """
        return th.stack([decoder(latent) for decoder, latent in zip(self.decoders, phi, strict=True)])

    def log_std(self) -> th.Tensor:
        """:return: ``(n_critics,)`` each critic's log pixel std"""
        return bounded_log_std(self.raw_log_std, self.min_std)

    def logits(self, phi: th.Tensor, psi: th.Tensor, pairwise: bool = True) -> th.Tensor:
        """
        :param phi: ``(n_critics, B, repr_dim)`` latents of each row
        :param psi: ``(n_critics, B, C * 64 * 64)`` goal images in [0, 1], flattened
        :param pairwise: If True, every row's density at every goal; else row ``i`` at goal ``i`` only
        :return: ``(n_critics, B, B)`` log-densities ``L[n, i, j] = log p_n(g_j | s_i, a_i)``, or their diagonal
        """
        means = self.mean_goal(phi).flatten(2).float()
        with full_precision(means):  # float32 sums over the pixels, also under bfloat16 autocast
            if pairwise:  # |g - m|^2 as |g|^2 + |m|^2 - 2 m.g: B x B pairs without a B x B x pixels tensor
                squared = psi.square().sum(-1)[:, None] + means.square().sum(-1)[..., None] - 2 * means @ psi.transpose(1, 2)
                squared = squared.clamp(min=0.0)
            else:
                squared = (psi - means).square().sum(-1)
            log_std = self.log_std().reshape(-1, *[1] * (squared.dim() - 1))
            return -0.5 * squared * th.exp(-2 * log_std) - means.shape[-1] * (log_std + 0.5 * np.log(2 * np.pi))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(repr_dim=self.repr_dim, min_std=self.min_std, decoder_channels=self.decoder_channels)
        return data
