"""A goal-conditioned tanh-Gaussian actor, and the policy around it that knows which observation keys it reads."""

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.preprocessing import preprocess_obs
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor, get_actor_critic_arch
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.sac.policies import LOG_STD_MAX, Actor
from torch import nn

from sb3_contrastive.common.extractors import CenteredCombinedExtractor
from sb3_contrastive.common.spaces import ACHIEVED_GOAL_KEY, GOAL_KEY, STATE_KEYS, check_goal_env_spaces
from sb3_contrastive.common.towers import create_tower

# How the actor's last layer gives the Gaussian's std: "softplus" (the paper's code, acme's
# NormalTanhDistribution: softplus(x) + min_std, whose gradient never dies) or "clamp"
# (SAC's exp(x) clamped to [min_std, exp(2)], whose gradient is 0 at the floor).
ACTOR_STDS = ("softplus", "clamp")
# Initial weights: "reference" (the paper's code: Glorot-uniform critic towers, VarianceScaling(1, fan_in,
# uniform) actor, zero biases) or "torch" (PyTorch's defaults).
WEIGHT_INITS = ("reference", "torch")
# Policy options that the algorithms set unless policy_kwargs does (benchmarks/experiments/ablations.md): the paper
# code's softplus std (as good as the clamp on the fast tasks, and its gradient never dies). Passed by the algorithms,
# not as the policy's default, so that zips whose policy_kwargs lack the option load with the clamped std they were
# trained with.
POLICY_DEFAULTS: dict[str, Any] = {"actor_std": "softplus"}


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


class GoalActor(Actor):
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


class GoalConditionedPolicy(BasePolicy):
    """
    A policy ``pi(a | s, g)``: the goal-conditioned actor, reading ``state_keys`` plus ``goal_key``. Subclasses add
    their critics in ``_build``, which each concrete policy calls at the end of its ``__init__``.

    :param observation_space: Dict observation space of the goal-conditioned env
    :param action_space: Bounded Box action space
    :param lr_schedule: Learning rate schedule
    :param net_arch: Hidden layer sizes: a list for every network, or ``dict(pi=[...], qf=[...])``
        for the actor and a critic (default ``[256, 256]``)
    :param activation_fn: Activation function
    :param layer_norm: Whether each hidden layer of every network is followed by a layer norm
    :param residual_block_size: Hidden layers per residual block of every network (0: plain MLPs; see ``create_tower``)
    :param actor_min_std: Smallest standard deviation of the actor's Gaussian
    :param actor_std: How the actor's std is made: ``"softplus"`` (the paper's code) or ``"clamp"`` (SAC's
        clamped ``exp``). The default here is the one of models saved before the option; the algorithms pass
        their own default (``POLICY_DEFAULTS``)
    :param weight_init: Initial weights: ``"torch"`` (PyTorch's defaults, which measured better) or
        ``"reference"`` (the paper's code: VarianceScaling(1, fan_in, uniform) actor, Glorot-uniform critic towers,
        zero biases)
    :param state_keys: Observation keys of the state ``s``
    :param goal_key: Observation key of the commanded goal
    :param achieved_goal_key: Observation key of the goal a state achieves (same shape as ``goal_key``)
    :param features_extractor_class: Features extractor class of every network input
        (``CombinedExtractor`` flattens vectors and runs the Nature CNN on images)
    :param features_extractor_kwargs: Its keyword arguments
    :param center_images: Whether every CNN reads its images minus their running mean image
        (``CenteredCombinedExtractor`` in place of ``CombinedExtractor``; the image-maze yaml entries)
    :param normalize_images: Whether to divide image observations by 255
    :param optimizer_class: Optimizer class of every network
    :param optimizer_kwargs: Its keyword arguments, excluding the learning rate
        (default for Adam: ``fused=True``, about 30 % faster updates on CPU than the per-tensor loop)
    """

    actor: GoalActor

    def __init__(
        self,
        observation_space: spaces.Dict,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        layer_norm: bool = False,
        residual_block_size: int = 0,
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
        self.layer_norm = layer_norm
        self.residual_block_size = residual_block_size
        self.center_images = center_images
        self.actor_min_std = actor_min_std
        self.actor_std = actor_std
        self.weight_init = weight_init
        self.state_keys = list(state_keys)
        self.goal_key = goal_key
        self.achieved_goal_key = achieved_goal_key

    @property
    def actor_space(self) -> spaces.Dict:
        """:return: The keys the actor reads: the state keys and the goal key"""
        return spaces.Dict({key: self.observation_space[key] for key in (*self.state_keys, self.goal_key)})  # type: ignore[index]

    def make_actor(self, features_extractor: BaseFeaturesExtractor) -> GoalActor:
        """
        :param features_extractor: The actor's features extractor (of ``actor_space``)
        :return: A new actor with this policy's settings
        """
        actor_arch, _ = get_actor_critic_arch(self.net_arch)
        return GoalActor(
            self.actor_space,
            self.action_space,  # type: ignore[arg-type]
            actor_arch,
            features_extractor,
            features_extractor.features_dim,
            activation_fn=self.activation_fn,
            min_std=self.actor_min_std,
            std_parameterization=self.actor_std,
            layer_norm=self.layer_norm,
            residual_block_size=self.residual_block_size,
            normalize_images=self.normalize_images,
        )

    def _build(self, lr_schedule: Schedule) -> None:
        self.actor = self.make_actor(self.features_extractor_class(self.actor_space, **self.features_extractor_kwargs))
        if self.weight_init == "reference":
            self._init_actor_reference()
        self.actor.optimizer = self.optimizer_class(self.actor.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def _init_actor_reference(self) -> None:
        """The paper code's initialisation of the actor's MLP heads (image encoders keep SB3's NatureCNN one)."""
        for head in (self.actor.latent_pi, self.actor.mu, self.actor.log_std):
            init_linear_layers(head, "fan_in")

    def state(self, obs: PyTorchObs) -> dict[str, th.Tensor]:
        """
        :param obs: Full observation dict
        :return: Its state keys
        """
        return {key: obs[key] for key in self.state_keys}  # type: ignore[index]

    def actor_input(self, obs: PyTorchObs, goals: th.Tensor) -> dict[str, th.Tensor]:
        """
        :param obs: Observation dict holding at least the state keys
        :param goals: Goals to command
        :return: The actor's input: the state keys and ``goals`` under the goal key
        """
        return {**self.state(obs), self.goal_key: goals}

    def actor_features(
        self,
        states: dict[str, th.Tensor],
        goals: th.Tensor,
        rows: th.Tensor,
        goal_index: th.Tensor,
        state_features: th.Tensor | None = None,
        goal_features: th.Tensor | None = None,
    ) -> th.Tensor:
        """
        The actor's input features of every row of the actor loss, each of the batch's states and goals encoded
        once (the algorithm's ``_actor_batch`` repeats them): each key's encoder of the actor's ``CombinedExtractor``
        on the batch, then picked per row.

        :param states: The batch's state keys
        :param goals: The batch's goals
        :param rows: Each actor row's state
        :param goal_index: Each actor row's goal
        :param state_features: A critic's features of ``states``, for a policy whose actor reads them
        :param goal_features: A critic's features of ``goals``, the same
        :return: ``(len(rows), features_dim)`` features
        """
        extractor = self.actor.features_extractor
        if not isinstance(extractor, CombinedExtractor):  # another extractor: the rows as they are
            actor_states = {key: value[rows] for key, value in states.items()}
            return self.actor.extract_features(self.actor_input(actor_states, goals[goal_index]), extractor)
        observations = preprocess_obs(
            self.actor_input(states, goals), self.actor.observation_space, normalize_images=self.actor.normalize_images
        )
        return th.cat(
            [
                encoder(observations[key])[goal_index if key == self.goal_key else rows]
                for key, encoder in extractor.extractors.items()
            ],
            dim=1,
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            layer_norm=self.layer_norm,
            residual_block_size=self.residual_block_size,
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
        if mode == self.training == self.actor.training:
            return
        self.actor.set_training_mode(mode)
        self.training = mode
