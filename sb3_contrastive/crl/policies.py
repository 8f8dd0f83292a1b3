"""Two-tower critic ``f(s, a, g) = phi(s, a) . psi(g)`` and goal-conditioned tanh-Gaussian actor."""

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, BasePolicy
from stable_baselines3.common.preprocessing import (
    get_action_dim,
    get_flattened_obs_dim,
    is_image_space,
    is_image_space_channels_first,
    preprocess_obs,
)
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor, get_actor_critic_arch
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import LOG_STD_MAX, Actor
from torch import nn

from sb3_contrastive.common.decoders import HA_SCHMIDHUBER_CHANNELS, IMAGE_SIZE, ImageDecoder
from sb3_contrastive.common.energies import ENERGIES, energy
from sb3_contrastive.common.extractors import CenteredCombinedExtractor
from sb3_contrastive.common.precision import full_precision
from sb3_contrastive.common.spaces import ACHIEVED_GOAL_KEY, GOAL_KEY, STATE_KEYS, check_goal_env_spaces
from sb3_contrastive.common.towers import create_tower

# How the actor's last layer gives the Gaussian's std: "softplus" (the paper's code, acme's
# NormalTanhDistribution: softplus(x) + min_std, whose gradient never dies) or "clamp"
# (SAC's exp(x) clamped to [min_std, exp(2)], whose gradient is 0 at the floor).
ACTOR_STDS = ("softplus", "clamp")
# Initial weights: "reference" (the paper's code: Glorot-uniform critic towers, VarianceScaling(1, fan_in,
# uniform) actor, zero biases) or "torch" (PyTorch's defaults).
WEIGHT_INITS = ("reference", "torch")
ACTOR_ENCODERS = ("own", "critic")
# Gaussians of the model-based baseline's mixture density (FutureStateModel) unless policy_kwargs say otherwise; the
# paper gives no density family, so this is ours. More components than modes fit faster: on the tests' 5-state
# chain, 5 components left a state uncovered for 2 seeds of 3 at the test's steps, 10 and 20 for none.
DENSITY_COMPONENTS = 10


def init_linear_layers(module: nn.Module, fan: str) -> None:
    """
    Uniform initial weights of variance ``1 / fan`` and zero biases for every ``nn.Linear`` of ``module``.

    :param module: The network
    :param fan: ``"fan_avg"`` (Glorot uniform: bound ``sqrt(6 / (fan_in + fan_out))``) or ``"fan_in"``
        (bound ``sqrt(3 / fan_in)``)
    """
    for layer in module.modules():
        if isinstance(layer, nn.Linear):
            fan_out, fan_in = layer.weight.shape
            scale = (fan_in + fan_out) / 2 if fan == "fan_avg" else fan_in
            nn.init.uniform_(layer.weight, -np.sqrt(3.0 / scale), np.sqrt(3.0 / scale))
            nn.init.zeros_(layer.bias)


class ContrastiveActor(Actor):
    """
    Tanh-squashed Gaussian actor ``pi(a | s, g)`` whose standard deviation is floored at ``min_std``.

    :param observation_space: Dict space of the state keys and the goal key the actor reads
    :param action_space: Action space
    :param net_arch: Hidden layer sizes
    :param features_extractor: Network turning the observation dict into a flat vector
    :param features_dim: Size of that vector
    :param activation_fn: Activation function
    :param min_std: Smallest standard deviation of the Gaussian before the tanh (1e-6 in the paper)
    :param std_parameterization: ``"softplus"`` (``softplus(x) + min_std``, the paper's code) or ``"clamp"``
        (``exp(x)`` clamped to ``[min_std, e^2]``, SAC's; the default, for models saved before the option)
    :param layer_norm: Whether each hidden layer is followed by a layer norm
    :param residual_block_size: Hidden layers per residual block (0: a plain MLP; see ``create_tower``)
    :param normalize_images: Whether to divide image observations by 255
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: BaseFeaturesExtractor,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        min_std: float = 1e-6,
        std_parameterization: str = "clamp",
        layer_norm: bool = False,
        residual_block_size: int = 0,
        normalize_images: bool = True,
    ):
        if std_parameterization not in ACTOR_STDS:
            raise ValueError(f"Unknown actor_std {std_parameterization!r}: choose one of {ACTOR_STDS}.")
        super().__init__(
            observation_space,
            action_space,
            net_arch,
            features_extractor,
            features_dim,
            activation_fn=activation_fn,
            normalize_images=normalize_images,
        )
        self.min_std = min_std
        self.std_parameterization = std_parameterization
        self.layer_norm = layer_norm
        self.residual_block_size = residual_block_size
        if layer_norm or residual_block_size > 0:
            self.latent_pi = create_tower(features_dim, -1, net_arch, activation_fn, layer_norm, residual_block_size)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            min_std=self.min_std,
            std_parameterization=self.std_parameterization,
            layer_norm=self.layer_norm,
            residual_block_size=self.residual_block_size,
        )
        return data

    def log_prob(self, obs: PyTorchObs, actions: th.Tensor) -> th.Tensor:
        """
        :param obs: Actor input (state keys and goal key)
        :param actions: Actions scaled to [-1, 1], e.g. those of a dataset
        :return: ``log pi(actions | obs)``
        """
        mean_actions, log_std, _ = self.get_action_dist_params(obs)
        return self.action_dist.proba_distribution(mean_actions, log_std).log_prob(actions)

    def get_action_dist_params(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor, dict[str, th.Tensor]]:
        return *self.dist_params_from_features(self.extract_features(obs, self.features_extractor)), {}

    def dist_params_from_features(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        :param features: Output of the features extractor
        :return: The mean and the log std of the Gaussian before the tanh
        """
        latent_pi = self.latent_pi(features)
        # float32 outputs also under bfloat16 autocast: the tanh-Gaussian's log-probabilities need them.
        raw_log_std = self.log_std(latent_pi).float()  # type: ignore[operator]
        if self.std_parameterization == "softplus":
            log_std = th.log(F.softplus(raw_log_std) + self.min_std)
        else:
            log_std = th.clamp(raw_log_std, np.log(self.min_std), LOG_STD_MAX)
        return self.mu(latent_pi).float(), log_std

    def action_log_prob_from_features(self, features: th.Tensor) -> tuple[th.Tensor, th.Tensor]:
        """
        ``action_log_prob`` from the features extractor's output, for features computed once and reused.

        :param features: Output of the features extractor
        :return: Sampled actions (reparameterised) and their log probabilities
        """
        return self.action_dist.log_prob_from_params(*self.dist_params_from_features(features))


class ContrastiveCritic(BaseModel):
    """
    ``n_critics`` inner-product critics ``f_n(s, a, g) = phi_n(s, a) . psi_n(g)``.

    The towers of all critics share one features extractor per input (state, goal); each critic has
    its own MLP heads.

    :param observation_space: Dict space of the state keys that feed ``phi``
    :param action_space: Action space
    :param goal_space: Dict space holding the single goal key that feeds ``psi``
    :param net_arch: Hidden layer sizes of each tower
    :param repr_dim: Size of the representations ``phi(s, a)`` and ``psi(g)``
    :param features_extractor_class: Features extractor class of the state and of the goal inputs
    :param features_extractor_kwargs: Its keyword arguments
    :param activation_fn: Activation function
    :param n_critics: Number of critics (2 for twin critics)
    :param energy: How representations make a logit: ``"dot"`` (the paper), ``"l2"``, ``"l2_squared"``
        or ``"cosine"`` (with a learned temperature, initialised at ``initial_temperature``)
    :param initial_temperature: Starting temperature of the ``"cosine"`` energy
    :param normalize_repr: Whether ``phi`` and ``psi`` are scaled to unit L2 norm (appendix G: tried, off)
    :param repr_activation_fn: Activation applied to the representations (e.g. ``nn.Tanh``; appendix G: off)
    :param layer_norm: Whether each hidden layer of the towers is followed by a layer norm
    :param residual_block_size: Hidden layers per residual block of the towers (0: a plain MLP; see ``create_tower``)
    :param normalize_images: Whether to divide image observations by 255
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        goal_space: spaces.Dict,
        net_arch: list[int],
        repr_dim: int = 64,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 1,
        energy: str = "dot",
        initial_temperature: float = 0.1,
        normalize_repr: bool = False,
        repr_activation_fn: type[nn.Module] | None = None,
        layer_norm: bool = False,
        residual_block_size: int = 0,
        normalize_images: bool = True,
    ):
        if energy not in ENERGIES:
            raise ValueError(f"Unknown energy {energy!r}: choose one of {ENERGIES}.")
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class=features_extractor_class,
            features_extractor_kwargs=features_extractor_kwargs,
            normalize_images=normalize_images,
        )
        self.goal_space = goal_space
        self.n_critics = n_critics
        self.energy = energy
        self.initial_temperature = initial_temperature
        self.normalize_repr = normalize_repr
        self.repr_activation_fn = repr_activation_fn
        self.layer_norm = layer_norm
        self.residual_block_size = residual_block_size
        # A parameter of the critic, so that its optimiser trains it and its state dict saves it.
        self.log_temperature = nn.Parameter(th.tensor(float(np.log(initial_temperature)))) if energy == "cosine" else None
        self.phi_extractor = self.make_features_extractor()
        self.psi_extractor = self._make_psi_extractor()
        tower_kwargs = dict(
            activation_fn=activation_fn,
            layer_norm=layer_norm,
            residual_block_size=residual_block_size,
            output_activation_fn=repr_activation_fn,
        )
        phi_input_dim = self.phi_extractor.features_dim + get_action_dim(action_space)
        self.phi_heads = nn.ModuleList(
            create_tower(phi_input_dim, repr_dim, net_arch, **tower_kwargs) for _ in range(n_critics)
        )
        self.psi_heads = self._make_psi_heads(repr_dim, net_arch, tower_kwargs)

    def _make_psi_extractor(self) -> BaseFeaturesExtractor:
        """:return: The features extractor of the goal, input of the ``psi`` towers"""
        return self.features_extractor_class(self.goal_space, **self.features_extractor_kwargs)

    def _make_psi_heads(self, repr_dim: int, net_arch: list[int], tower_kwargs: dict[str, Any]) -> nn.ModuleList:
        """:return: One ``psi`` tower per critic, from the goal's features to ``repr_dim``"""
        return nn.ModuleList(
            create_tower(self.psi_extractor.features_dim, repr_dim, net_arch, **tower_kwargs) for _ in range(self.n_critics)
        )

    def _represent(self, heads: nn.ModuleList, inputs: th.Tensor) -> th.Tensor:
        representations = th.stack([head(inputs) for head in heads]).float()  # float32 also under bfloat16 autocast
        return F.normalize(representations, dim=-1) if self.normalize_repr else representations

    def state_features(self, obs: PyTorchObs) -> th.Tensor:
        """
        :param obs: Observations holding at least the keys of ``observation_space`` (other keys are ignored)
        :return: The state's features, input of ``phi`` with the action
        """
        return self.extract_features({key: obs[key] for key in self.observation_space.spaces}, self.phi_extractor)  # type: ignore[index]

    def phi_from_features(self, state_features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param state_features: Output of ``state_features``, which several action batches can share
        :param actions: Actions scaled to [-1, 1]
        :return: ``(n_critics, B, repr_dim)`` state-action representations
        """
        return self._represent(self.phi_heads, th.cat([state_features, actions], dim=1))

    def phi(self, obs: PyTorchObs, actions: th.Tensor) -> th.Tensor:
        """
        :param obs: State observations (the keys of ``observation_space``)
        :param actions: Actions scaled to [-1, 1]
        :return: ``(n_critics, B, repr_dim)`` state-action representations
        """
        return self.phi_from_features(self.state_features(obs), actions)

    def goal_features(self, goals: PyTorchObs) -> th.Tensor:
        """
        :param goals: Observations holding the key of ``goal_space`` (other keys are ignored)
        :return: The goal's features, input of ``psi``
        """
        goals = {key: goals[key] for key in self.goal_space.spaces}  # type: ignore[index]
        return self.psi_extractor(preprocess_obs(goals, self.goal_space, normalize_images=self.normalize_images))

    def psi_from_features(self, goal_features: th.Tensor) -> th.Tensor:
        """
        :param goal_features: Output of ``goal_features``
        :return: ``(n_critics, B, repr_dim)`` goal representations
        """
        return self._represent(self.psi_heads, goal_features)

    def psi(self, goals: PyTorchObs) -> th.Tensor:
        """
        :param goals: Observations holding the key of ``goal_space`` (other keys are ignored)
        :return: ``(n_critics, B, repr_dim)`` goal representations
        """
        return self.psi_from_features(self.goal_features(goals))

    def logits(self, phi: th.Tensor, psi: th.Tensor, pairwise: bool = True) -> th.Tensor:
        """
        :param phi: ``(n_critics, B, repr_dim)`` state-action representations
        :param psi: ``(n_critics, B, repr_dim)`` goal representations
        :param pairwise: If True, all ``B x B`` pairs; else row ``i`` with goal ``i`` only
        :return: ``(n_critics, B, B)`` logits ``L[n, i, j] = f_n(s_i, a_i, g_j)``, or their ``(n_critics, B)`` diagonal
        """
        return energy(phi, psi, self.energy, self.log_temperature, pairwise=pairwise)

    def forward(self, obs: PyTorchObs, actions: th.Tensor, goals: PyTorchObs) -> th.Tensor:
        """
        :return: ``(n_critics, B, B)`` logits ``L[n, i, j] = f_n(s_i, a_i, g_j)``
        """
        return self.logits(self.phi(obs, actions), self.psi(goals))

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            goal_space=self.goal_space,
            n_critics=self.n_critics,
            energy=self.energy,
            initial_temperature=self.initial_temperature,
            normalize_repr=self.normalize_repr,
            repr_activation_fn=self.repr_activation_fn,
            layer_norm=self.layer_norm,
            residual_block_size=self.residual_block_size,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
        )
        return data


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


class CriticFeatures(BaseFeaturesExtractor):
    """
    The actor's features extractor when it reads the critic's encoders (as DrQ and SAC-AE do): the critic's
    state features (``phi``'s extractor) and goal features (``psi``'s), detached, so that only the critic's
    loss trains the encoders. The critic is held without being registered: its parameters stay out of the
    actor's parameters, optimiser and state dict.

    :param observation_space: The actor's space (the state keys and the goal key)
    :param critic: The critic whose extractors it reads
    """

    def __init__(self, observation_space: spaces.Dict, critic: "ContrastiveCritic"):
        super().__init__(observation_space, critic.phi_extractor.features_dim + critic.psi_extractor.features_dim)
        object.__setattr__(self, "critic", critic)

    def forward(self, observations: dict[str, th.Tensor]) -> th.Tensor:
        critic: ContrastiveCritic = self.critic  # type: ignore[assignment]
        state = {key: observations[key] for key in critic.observation_space.spaces}  # type: ignore[union-attr]
        goal = {key: observations[key] for key in critic.goal_space.spaces}  # type: ignore[union-attr]
        with th.no_grad():
            return th.cat([critic.phi_extractor(state), critic.psi_extractor(goal)], dim=1)


class ContrastivePolicy(BasePolicy):
    """
    Policy of contrastive RL: the two-tower critic and the goal-conditioned actor.

    Which observation keys feed which network is explicit: ``phi`` reads ``state_keys`` and the action,
    ``psi`` reads a goal shaped like ``goal_key`` (in training, the ``achieved_goal_key`` of a future
    state), and the actor reads ``state_keys`` plus ``goal_key``.

    :param observation_space: Dict observation space of the goal-conditioned env
    :param action_space: Bounded Box action space
    :param lr_schedule: Learning rate schedule
    :param net_arch: Hidden layer sizes: a list for every network, or ``dict(pi=[...], qf=[...])``
        for the actor and the critic towers (default ``[256, 256]``)
    :param activation_fn: Activation function
    :param repr_dim: Size of the representations ``phi(s, a)`` and ``psi(g)``
    :param n_critics: Number of critics (2 for twin critics, the actor then uses their minimum)
    :param energy: Critic energy: ``"dot"`` (the paper), ``"l2"``, ``"l2_squared"`` or ``"cosine"``
        (cosine similarity over a learned temperature)
    :param initial_temperature: Starting temperature of the ``"cosine"`` energy
    :param normalize_repr: Whether ``phi`` and ``psi`` are scaled to unit L2 norm (appendix G: tried, off)
    :param repr_activation_fn: Activation applied to the representations (e.g. ``nn.Tanh``; appendix G: off)
    :param layer_norm: Whether each hidden layer of every network is followed by a layer norm
    :param residual_block_size: Hidden layers per residual block of every network (0: plain MLPs; 4 and
        ``net_arch=[256] * 9`` or deeper build the residual towers of the 1000-layer networks work)
    :param target_critic: Whether to keep a Polyak-averaged copy of the critic (``critic_target``), which
        the TD objectives need; ``ContrastiveRL`` sets it from its ``loss``
    :param final_layer_init: Half-width of the uniform initial weights of the critic towers' output layers (zero
        biases), e.g. 1e-12 as stable contrastive RL's code (Zheng et al. 2023) starts them near zero; None keeps
        ``weight_init``'s
    :param actor_encoder: What the actor reads: ``"own"`` (its own features extractor, e.g. CNNs on image
        observations and goals; the paper code's image actor has its own encoder) or ``"critic"`` (the critic's
        state and goal features, detached, as DrQ and SAC-AE; for images, half the CNN passes per update)
    :param goal_conditioned_critic: Whether ``phi`` also reads a commanded goal, ``phi(s, a, g) . psi(g_future)``
        (TD InfoNCE's critic, its code's ``networks.py``); ``ContrastiveRL`` sets it from its ``loss``
    :param density_components: 0 for the contrastive critic; ``k > 0`` for the model-based baseline's density critic,
        a mixture of ``k`` Gaussians over a vector goal (``FutureStateModel``), or for an image goal a decoder of the
        future image with one pixel std and no mixture (``FutureImageModel``); ``ContrastiveRL`` sets it from its ``loss``
    :param density_min_std: Smallest standard deviation of those Gaussians, in the goal's units (0.01: a fifth of
        the 5 cm success radius of the fetch and sawyer tasks, ours; the paper gives none), or of a pixel in [0, 1]
    :param decoder_channels: The image decoder's dense width and first three channel counts (Ha and Schmidhuber's by
        default; ``ImageDecoder``), for ``FutureImageModel``
    :param actor_min_std: Smallest standard deviation of the actor's Gaussian
    :param actor_std: How the actor's std is made: ``"softplus"`` (the paper's code) or ``"clamp"`` (SAC's
        clamped ``exp``). The default here is the one of models saved before the option; ``ContrastiveRL``
        passes its own default (``POLICY_DEFAULTS``)
    :param weight_init: Initial weights: ``"torch"`` (PyTorch's defaults, which measured better) or
        ``"reference"`` (the paper's code: Glorot-uniform critic towers, VarianceScaling(1, fan_in, uniform)
        actor, zero biases)
    :param state_keys: Observation keys of the state ``s``
    :param goal_key: Observation key of the commanded goal
    :param achieved_goal_key: Observation key of the goal a state achieves (same shape as ``goal_key``)
    :param features_extractor_class: Features extractor class of every network input
        (``CombinedExtractor`` flattens vectors and runs the Nature CNN on images)
    :param features_extractor_kwargs: Its keyword arguments
    :param center_images: Whether every CNN reads its images minus their running mean image
        (``CenteredCombinedExtractor`` in place of ``CombinedExtractor``; the image-maze yaml entries)
    :param normalize_images: Whether to divide image observations by 255
    :param optimizer_class: Optimizer class of the actor and of the critic
    :param optimizer_kwargs: Its keyword arguments, excluding the learning rate
        (default for Adam: ``fused=True``, about 30 % faster updates on CPU than the per-tensor loop)
    """

    actor: ContrastiveActor
    critic: ContrastiveCritic

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        repr_dim: int = 64,
        n_critics: int = 1,
        energy: str = "dot",
        initial_temperature: float = 0.1,
        normalize_repr: bool = False,
        repr_activation_fn: type[nn.Module] | None = None,
        layer_norm: bool = False,
        residual_block_size: int = 0,
        target_critic: bool = False,
        final_layer_init: float | None = None,
        actor_encoder: str = "own",
        goal_conditioned_critic: bool = False,
        density_components: int = 0,
        density_min_std: float = 0.01,
        decoder_channels: Sequence[int] = HA_SCHMIDHUBER_CHANNELS,
        actor_min_std: float = 1e-6,
        actor_std: str = "clamp",
        weight_init: str = "torch",
        state_keys: Sequence[str] = STATE_KEYS,
        goal_key: str = GOAL_KEY,
        achieved_goal_key: str = ACHIEVED_GOAL_KEY,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        center_images: bool = False,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        check_goal_env_spaces(observation_space, action_space, state_keys, goal_key, achieved_goal_key)
        if center_images:
            if not issubclass(features_extractor_class, CombinedExtractor):
                raise ValueError(
                    "center_images subtracts the running mean image before CombinedExtractor's CNNs, but the "
                    f"features extractor is {features_extractor_class.__name__}: keep the default extractor with it."
                )
            features_extractor_class = CenteredCombinedExtractor
        if weight_init not in WEIGHT_INITS:
            raise ValueError(f"Unknown weight_init {weight_init!r}: choose one of {WEIGHT_INITS}.")
        if optimizer_kwargs is None and optimizer_class is th.optim.Adam:
            optimizer_kwargs = {"fused": True}
        super().__init__(
            observation_space,
            action_space,
            features_extractor_class,
            features_extractor_kwargs,
            optimizer_class=optimizer_class,
            optimizer_kwargs=optimizer_kwargs,
            normalize_images=normalize_images,
            squash_output=True,
        )
        self.net_arch = [256, 256] if net_arch is None else net_arch
        self.activation_fn = activation_fn
        self.repr_dim = repr_dim
        self.n_critics = n_critics
        self.energy = energy
        self.initial_temperature = initial_temperature
        self.normalize_repr = normalize_repr
        self.repr_activation_fn = repr_activation_fn
        self.layer_norm = layer_norm
        self.residual_block_size = residual_block_size
        self.target_critic = target_critic
        self.goal_conditioned_critic = goal_conditioned_critic
        self.density_components = density_components
        self.density_min_std = density_min_std
        self.decoder_channels = tuple(decoder_channels)
        if final_layer_init is not None and final_layer_init < 0:
            raise ValueError(f"final_layer_init is a half-width of uniform weights: None or >= 0, got {final_layer_init}.")
        self.final_layer_init = final_layer_init
        if actor_encoder not in ACTOR_ENCODERS:
            raise ValueError(f"Unknown actor_encoder {actor_encoder!r}: choose one of {ACTOR_ENCODERS}.")
        if actor_encoder == "critic" and goal_conditioned_critic:
            raise ValueError(
                "actor_encoder='critic' reads phi's state features, which a goal-conditioned critic mixes with its goal: "
                "use actor_encoder='own' with goal_conditioned_critic."
            )
        self.actor_encoder = actor_encoder
        self.center_images = center_images
        self.actor_min_std = actor_min_std
        self.actor_std = actor_std
        self.weight_init = weight_init
        self.state_keys = list(state_keys)
        self.goal_key = goal_key
        self.achieved_goal_key = achieved_goal_key
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        actor_arch, critic_arch = get_actor_critic_arch(self.net_arch)
        state_space = spaces.Dict({key: self.observation_space[key] for key in self.state_keys})
        goal_space = spaces.Dict({self.goal_key: self.observation_space[self.goal_key]})
        actor_space = spaces.Dict({**state_space.spaces, **goal_space.spaces})
        # phi reads the state keys, and with a goal-conditioned critic the commanded goal too.
        critic_space = actor_space if self.goal_conditioned_critic else state_space
        if self.actor_encoder == "critic":  # the critic first (it holds the encoders), then the actor reading it
            self.critic = self.make_critic(critic_space, goal_space, critic_arch)
            actor_extractor: BaseFeaturesExtractor = CriticFeatures(actor_space, self.critic)
        else:
            actor_extractor = self.features_extractor_class(actor_space, **self.features_extractor_kwargs)
        self.actor = ContrastiveActor(
            actor_space,
            self.action_space,  # type: ignore[arg-type]
            actor_arch,
            actor_extractor,
            actor_extractor.features_dim,
            activation_fn=self.activation_fn,
            min_std=self.actor_min_std,
            std_parameterization=self.actor_std,
            layer_norm=self.layer_norm,
            residual_block_size=self.residual_block_size,
            normalize_images=self.normalize_images,
        )
        if self.actor_encoder == "own":
            self.critic = self.make_critic(critic_space, goal_space, critic_arch)
        if self.weight_init == "reference":
            # The MLP heads only: image encoders keep their own (SB3's NatureCNN) initialisation.
            for head in (self.actor.latent_pi, self.actor.mu, self.actor.log_std):
                init_linear_layers(head, "fan_in")
            for heads in (self.critic.phi_heads, self.critic.psi_heads):
                init_linear_layers(heads, "fan_avg")
        if self.final_layer_init is not None:
            for head in (*self.critic.phi_heads, *self.critic.psi_heads):
                output = [layer for layer in head if isinstance(layer, nn.Linear)][-1]
                nn.init.uniform_(output.weight, -self.final_layer_init, self.final_layer_init)
                nn.init.zeros_(output.bias)
        self.critic_target: ContrastiveCritic | None = None
        if self.target_critic:
            self.critic_target = self.make_critic(critic_space, goal_space, critic_arch)
            self.critic_target.load_state_dict(self.critic.state_dict())
            self.critic_target.set_training_mode(False)
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
        self.critic.optimizer = self.optimizer_class(self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def make_critic(self, state_space: spaces.Dict, goal_space: spaces.Dict, net_arch: list[int]) -> ContrastiveCritic:
        """
        :param state_space: Space of the inputs of ``phi`` besides the action (the state keys, and the goal key
            with ``goal_conditioned_critic``)
        :param goal_space: Space of the goal key
        :param net_arch: Hidden layer sizes of each tower
        :return: A new critic with this policy's settings
        """
        # The density's output size follows from the goal (FutureStateModel); the contrastive towers' is repr_dim.
        (goal,) = goal_space.spaces.values()
        if not self.density_components:
            kind, own = ContrastiveCritic, {"repr_dim": self.repr_dim}
        elif is_image_space(goal):
            kind = FutureImageModel
            own = {"repr_dim": self.repr_dim, "min_std": self.density_min_std, "decoder_channels": self.decoder_channels}
        else:
            kind, own = FutureStateModel, {"n_components": self.density_components, "min_std": self.density_min_std}
        return kind(
            state_space,
            self.action_space,  # type: ignore[arg-type]
            goal_space,
            net_arch,
            **own,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
            activation_fn=self.activation_fn,
            n_critics=self.n_critics,
            energy=self.energy,
            initial_temperature=self.initial_temperature,
            normalize_repr=self.normalize_repr,
            repr_activation_fn=self.repr_activation_fn,
            layer_norm=self.layer_norm,
            residual_block_size=self.residual_block_size,
            normalize_images=self.normalize_images,
        )

    def state(self, obs: PyTorchObs) -> dict[str, th.Tensor]:
        """
        :param obs: Full observation dict
        :return: Its state keys, the input of ``phi``
        """
        return {key: obs[key] for key in self.state_keys}  # type: ignore[index]

    def actor_input(self, obs: PyTorchObs, goals: th.Tensor) -> dict[str, th.Tensor]:
        """
        :param obs: Observation dict holding at least the state keys
        :param goals: Goals to command
        :return: The actor's input: the state keys and ``goals`` under the goal key
        """
        return {**self.state(obs), self.goal_key: goals}

    def critic_input(self, obs: PyTorchObs, goals: th.Tensor) -> dict[str, th.Tensor]:
        """
        :param obs: Observation dict holding at least the state keys
        :param goals: Goals that condition ``phi`` (used only with ``goal_conditioned_critic``)
        :return: The input of ``phi`` besides the action
        """
        return self.actor_input(obs, goals) if self.goal_conditioned_critic else self.state(obs)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            repr_dim=self.repr_dim,
            n_critics=self.n_critics,
            energy=self.energy,
            initial_temperature=self.initial_temperature,
            normalize_repr=self.normalize_repr,
            repr_activation_fn=self.repr_activation_fn,
            layer_norm=self.layer_norm,
            residual_block_size=self.residual_block_size,
            target_critic=self.target_critic,
            final_layer_init=self.final_layer_init,
            actor_encoder=self.actor_encoder,
            goal_conditioned_critic=self.goal_conditioned_critic,
            density_components=self.density_components,
            density_min_std=self.density_min_std,
            decoder_channels=self.decoder_channels,
            actor_min_std=self.actor_min_std,
            actor_std=self.actor_std,
            weight_init=self.weight_init,
            state_keys=self.state_keys,
            goal_key=self.goal_key,
            achieved_goal_key=self.achieved_goal_key,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
            center_images=self.center_images,
            normalize_images=self.normalize_images,
            optimizer_class=self.optimizer_class,
            optimizer_kwargs=self.optimizer_kwargs,
            lr_schedule=self._dummy_schedule,
        )
        return data

    def forward(self, obs: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self._predict(obs, deterministic=deterministic)

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self.actor(self.actor_input(observation, observation[self.goal_key]), deterministic)  # type: ignore[index]

    def set_training_mode(self, mode: bool) -> None:
        # predict() calls this at every env step: walking every submodule each time costs ~0.3 ms a step.
        if mode == self.training == self.actor.training == self.critic.training:
            return
        self.actor.set_training_mode(mode)
        self.critic.set_training_mode(mode)
        self.training = mode


MultiInputPolicy = ContrastivePolicy
