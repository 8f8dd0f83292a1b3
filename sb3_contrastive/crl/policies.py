"""The policy of contrastive RL: the goal-conditioned actor beside the two-tower critic, and which keys each reads."""

from collections.abc import Sequence
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.preprocessing import is_image_space
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor, CombinedExtractor, get_actor_critic_arch
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from torch import nn

from sb3_contrastive.common.policies import POLICY_DEFAULTS, GoalConditionedPolicy, init_linear_layers
from sb3_contrastive.common.spaces import ACHIEVED_GOAL_KEY, GOAL_KEY, STATE_KEYS
from sb3_contrastive.crl.critics import ContrastiveCritic, CriticFeatures
from sb3_contrastive.crl.decoders import HA_SCHMIDHUBER_CHANNELS
from sb3_contrastive.crl.density import FutureImageModel, FutureStateModel

# What the actor reads: its own features extractor, or the critic's encoders (CriticFeatures).
ACTOR_ENCODERS = ("auto", "own", "critic")
# ContrastiveRL's policy defaults beside the algorithms' shared ones: the actor on the critic's image encoders where
# there are images (10.3 against 19.5 GFLOP an image update, benchmarks/experiments/image_update_costs.md). Passed by
# the algorithm, not as the policy's default, so that zips whose policy_kwargs lack it load with the actor's own CNNs.
CRL_POLICY_DEFAULTS: dict[str, Any] = {**POLICY_DEFAULTS, "actor_encoder": "auto"}


class ContrastivePolicy(GoalConditionedPolicy):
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
        observations and goals; the paper code's image actor has its own encoder), ``"critic"`` (the critic's
        state and goal features, detached, as DrQ and SAC-AE; for images, half the CNN passes per update: 10.3
        against 19.5 GFLOP at batch 256 on the image maze, benchmarks/experiments/image_update_costs.md) or
        ``"auto"``: ``"critic"`` where a state or goal key holds images and the critic is contrastive and not
        goal-conditioned (the yaml's image entries, which learn the image maze with it), else ``"own"``. The
        default here is the one of models saved before ``"auto"``; ``ContrastiveRL`` passes ``"auto"``
        (``CRL_POLICY_DEFAULTS``)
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
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            net_arch,
            activation_fn,
            layer_norm,
            residual_block_size,
            actor_min_std,
            actor_std,
            weight_init,
            state_keys,
            goal_key,
            achieved_goal_key,
            features_extractor_class,
            features_extractor_kwargs,
            center_images,
            normalize_images,
            optimizer_class,
            optimizer_kwargs,
        )
        self.repr_dim = repr_dim
        self.n_critics = n_critics
        self.energy = energy
        self.initial_temperature = initial_temperature
        self.normalize_repr = normalize_repr
        self.repr_activation_fn = repr_activation_fn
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
        if actor_encoder == "auto":
            images = any(is_image_space(observation_space[key]) for key in (*self.state_keys, self.goal_key))
            actor_encoder = "critic" if images and not goal_conditioned_critic and not density_components else "own"
        if actor_encoder == "critic" and goal_conditioned_critic:
            raise ValueError(
                "actor_encoder='critic' reads phi's state features, which a goal-conditioned critic mixes with its goal: "
                "use actor_encoder='own' with goal_conditioned_critic."
            )
        self.actor_encoder = actor_encoder
        self._build(lr_schedule)

    def _build(self, lr_schedule: Schedule) -> None:
        _, critic_arch = get_actor_critic_arch(self.net_arch)
        state_space = spaces.Dict({key: self.observation_space[key] for key in self.state_keys})
        goal_space = spaces.Dict({self.goal_key: self.observation_space[self.goal_key]})
        # phi reads the state keys, and with a goal-conditioned critic the commanded goal too.
        critic_space = self.actor_space if self.goal_conditioned_critic else state_space
        if self.actor_encoder == "critic":  # the critic first (it holds the encoders), then the actor reading it
            self.critic = self.make_critic(critic_space, goal_space, critic_arch)
            self.actor = self.make_actor(CriticFeatures(self.actor_space, self.critic))
        else:
            self.actor = self.make_actor(self.features_extractor_class(self.actor_space, **self.features_extractor_kwargs))
            self.critic = self.make_critic(critic_space, goal_space, critic_arch)
        if self.weight_init == "reference":
            # The MLP heads only: image encoders keep their own (SB3's NatureCNN) initialisation.
            self._init_actor_reference()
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

    def critic_input(self, obs: PyTorchObs, goals: th.Tensor) -> dict[str, th.Tensor]:
        """
        :param obs: Observation dict holding at least the state keys
        :param goals: Goals that condition ``phi`` (used only with ``goal_conditioned_critic``)
        :return: The input of ``phi`` besides the action
        """
        return self.actor_input(obs, goals) if self.goal_conditioned_critic else self.state(obs)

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
        ``GoalConditionedPolicy.actor_features``; with ``actor_encoder="critic"``, the critic pass's features, detached.

        :param states: The batch's state keys
        :param goals: The batch's goals
        :param rows: Each actor row's state
        :param goal_index: Each actor row's goal
        :param state_features: The critic's features of ``states`` (needed with ``actor_encoder="critic"`` only)
        :param goal_features: The critic's features of ``goals`` (the same)
        :return: ``(len(rows), features_dim)`` features
        """
        if self.actor_encoder == "critic":
            assert state_features is not None and goal_features is not None
            return th.cat([state_features.detach()[rows], goal_features.detach()[goal_index]], dim=1)
        return super().actor_features(states, goals, rows, goal_index)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            repr_dim=self.repr_dim,
            n_critics=self.n_critics,
            energy=self.energy,
            initial_temperature=self.initial_temperature,
            normalize_repr=self.normalize_repr,
            repr_activation_fn=self.repr_activation_fn,
            target_critic=self.target_critic,
            final_layer_init=self.final_layer_init,
            actor_encoder=self.actor_encoder,
            goal_conditioned_critic=self.goal_conditioned_critic,
            density_components=self.density_components,
            density_min_std=self.density_min_std,
            decoder_channels=self.decoder_channels,
        )
        return data

    def set_training_mode(self, mode: bool) -> None:
        # predict() calls this at every env step: walking every submodule each time costs ~0.3 ms a step.
        if mode == self.training == self.actor.training == self.critic.training:
            return
        self.actor.set_training_mode(mode)
        self.critic.set_training_mode(mode)
        self.training = mode


MultiInputPolicy = ContrastivePolicy
