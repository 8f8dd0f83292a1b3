"""Two-tower critic ``f(s, a, g) = phi(s, a) . psi(g)`` and goal-conditioned tanh-Gaussian actor."""

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, BasePolicy
from stable_baselines3.common.preprocessing import get_action_dim, preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor, create_mlp, get_actor_critic_arch
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import LOG_STD_MAX, Actor
from torch import nn

from sb3_contrastive.common.energies import ENERGIES, energy
from sb3_contrastive.common.spaces import ACHIEVED_GOAL_KEY, GOAL_KEY, STATE_KEYS, check_goal_env_spaces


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
        normalize_images: bool = True,
    ):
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

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(min_std=self.min_std)
        return data

    def get_action_dist_params(self, obs: PyTorchObs) -> tuple[th.Tensor, th.Tensor, dict[str, th.Tensor]]:
        latent_pi = self.latent_pi(self.extract_features(obs, self.features_extractor))
        log_std = th.clamp(self.log_std(latent_pi), np.log(self.min_std), LOG_STD_MAX)  # type: ignore[operator]
        return self.mu(latent_pi), log_std, {}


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
        # A parameter of the critic, so that its optimiser trains it and its state dict saves it.
        self.log_temperature = nn.Parameter(th.tensor(float(np.log(initial_temperature)))) if energy == "cosine" else None
        self.phi_extractor = self.make_features_extractor()
        self.psi_extractor = features_extractor_class(goal_space, **self.features_extractor_kwargs)
        phi_input_dim = self.phi_extractor.features_dim + get_action_dim(action_space)
        self.phi_heads = nn.ModuleList(
            nn.Sequential(*create_mlp(phi_input_dim, repr_dim, net_arch, activation_fn)) for _ in range(n_critics)
        )
        self.psi_heads = nn.ModuleList(
            nn.Sequential(*create_mlp(self.psi_extractor.features_dim, repr_dim, net_arch, activation_fn))
            for _ in range(n_critics)
        )

    def state_features(self, obs: PyTorchObs) -> th.Tensor:
        """
        :param obs: State observations (the keys of ``observation_space``)
        :return: The state's features, input of ``phi`` with the action
        """
        return self.extract_features(obs, self.phi_extractor)

    def phi_from_features(self, state_features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """
        :param state_features: Output of ``state_features``, which several action batches can share
        :param actions: Actions scaled to [-1, 1]
        :return: ``(n_critics, B, repr_dim)`` state-action representations
        """
        inputs = th.cat([state_features, actions], dim=1)
        return th.stack([head(inputs) for head in self.phi_heads])

    def phi(self, obs: PyTorchObs, actions: th.Tensor) -> th.Tensor:
        """
        :param obs: State observations (the keys of ``observation_space``)
        :param actions: Actions scaled to [-1, 1]
        :return: ``(n_critics, B, repr_dim)`` state-action representations
        """
        return self.phi_from_features(self.state_features(obs), actions)

    def psi(self, goals: PyTorchObs) -> th.Tensor:
        """
        :param goals: Goal observations (the key of ``goal_space``)
        :return: ``(n_critics, B, repr_dim)`` goal representations
        """
        features = self.psi_extractor(preprocess_obs(goals, self.goal_space, normalize_images=self.normalize_images))
        return th.stack([head(features) for head in self.psi_heads])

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
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
        )
        return data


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
    :param actor_min_std: Smallest standard deviation of the actor's Gaussian
    :param state_keys: Observation keys of the state ``s``
    :param goal_key: Observation key of the commanded goal
    :param achieved_goal_key: Observation key of the goal a state achieves (same shape as ``goal_key``)
    :param features_extractor_class: Features extractor class of every network input
        (``CombinedExtractor`` flattens vectors and runs the Nature CNN on images)
    :param features_extractor_kwargs: Its keyword arguments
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
        actor_min_std: float = 1e-6,
        state_keys: Sequence[str] = STATE_KEYS,
        goal_key: str = GOAL_KEY,
        achieved_goal_key: str = ACHIEVED_GOAL_KEY,
        features_extractor_class: type[BaseFeaturesExtractor] = CombinedExtractor,
        features_extractor_kwargs: dict[str, Any] | None = None,
        normalize_images: bool = True,
        optimizer_class: type[th.optim.Optimizer] = th.optim.Adam,
        optimizer_kwargs: dict[str, Any] | None = None,
    ):
        check_goal_env_spaces(observation_space, action_space, state_keys, goal_key, achieved_goal_key)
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
        self.actor_min_std = actor_min_std
        self.state_keys = list(state_keys)
        self.goal_key = goal_key
        self.achieved_goal_key = achieved_goal_key
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        actor_arch, critic_arch = get_actor_critic_arch(self.net_arch)
        state_space = spaces.Dict({key: self.observation_space[key] for key in self.state_keys})
        goal_space = spaces.Dict({self.goal_key: self.observation_space[self.goal_key]})
        actor_space = spaces.Dict({**state_space.spaces, **goal_space.spaces})
        actor_extractor = self.features_extractor_class(actor_space, **self.features_extractor_kwargs)
        self.actor = ContrastiveActor(
            actor_space,
            self.action_space,  # type: ignore[arg-type]
            actor_arch,
            actor_extractor,
            actor_extractor.features_dim,
            activation_fn=self.activation_fn,
            min_std=self.actor_min_std,
            normalize_images=self.normalize_images,
        )
        self.critic = ContrastiveCritic(
            state_space,
            self.action_space,  # type: ignore[arg-type]
            goal_space,
            critic_arch,
            repr_dim=self.repr_dim,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
            activation_fn=self.activation_fn,
            n_critics=self.n_critics,
            energy=self.energy,
            initial_temperature=self.initial_temperature,
            normalize_images=self.normalize_images,
        )
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)
        self.critic.optimizer = self.optimizer_class(self.critic.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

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

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            repr_dim=self.repr_dim,
            n_critics=self.n_critics,
            energy=self.energy,
            initial_temperature=self.initial_temperature,
            actor_min_std=self.actor_min_std,
            state_keys=self.state_keys,
            goal_key=self.goal_key,
            achieved_goal_key=self.achieved_goal_key,
            features_extractor_class=self.features_extractor_class,
            features_extractor_kwargs=self.features_extractor_kwargs,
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
