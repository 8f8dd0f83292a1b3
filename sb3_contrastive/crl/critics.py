"""The two-tower critic ``f(s, a, g) = phi(s, a) . psi(g)``, and the actor's view of its encoders."""

from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel
from stable_baselines3.common.preprocessing import get_action_dim, preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor
from stable_baselines3.common.type_aliases import PyTorchObs
from torch import nn

from sb3_contrastive.common.towers import create_tower
from sb3_contrastive.crl.energies import ENERGIES, energy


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
