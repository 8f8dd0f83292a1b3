"""Contrastive RL (Eysenbach, Zhang, Salakhutdinov and Levine, NeurIPS 2022)."""

import re
from collections import defaultdict
from typing import Any, ClassVar, TypeVar

import numpy as np
import torch as th
import torch.nn.functional as F
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule
from stable_baselines3.common.utils import FloatSchedule, get_parameters_by_name, polyak_update, update_learning_rate

from sb3_contrastive.common.buffers import EpisodicGoalBuffer, GoalReplayBufferSamples
from sb3_contrastive.common.off_policy import GoalOffPolicyAlgorithm
from sb3_contrastive.common.precision import autocast
from sb3_contrastive.common.random_state import set_random_state
from sb3_contrastive.crl.density import DENSITY_COMPONENTS
from sb3_contrastive.crl.losses import CRITIC_LOSSES, logit_separation
from sb3_contrastive.crl.options import check_options
from sb3_contrastive.crl.policies import CRL_POLICY_DEFAULTS, ContrastivePolicy, MultiInputPolicy

SelfContrastiveRL = TypeVar("SelfContrastiveRL", bound="ContrastiveRL")


class ContrastiveRL(GoalOffPolicyAlgorithm):
    """
    Contrastive RL: goal-conditioned RL whose critic ``f(s, a, g) = phi(s, a) . psi(g)`` is trained by
    contrastive learning to classify future goals of a transition against goals of other transitions.
    No reward and no TD backup are used: at the NCE optimum ``exp f`` is (up to a constant) the
    discounted occupancy ``p(s_t+ = g | s, a) / p(g)``, i.e. the Q-function of the goal-reaching reward
    (Proposition 1). The actor maximises ``f(s, pi(s, g), g)``.

    Paper: https://arxiv.org/abs/2206.07568. Defaults follow its Table 2 (state-based, online).

    :param policy: The policy model to use (``"MultiInputPolicy"`` or a ``ContrastivePolicy`` subclass)
    :param env: The goal-conditioned environment (Dict observations) to learn from
        (if registered in Gymnasium, can be str; can be None for loading trained models)
    :param learning_rate: Adam learning rate of the actor, the critic and the entropy coefficient
        (can be a function of the remaining progress)
    :param actor_learning_rate: The actor's own learning rate, or schedule (TD InfoNCE's code: 5e-5 against its
        critic's 3e-4); None: ``learning_rate``
    :param buffer_size: Size of the replay buffer, in stored states
    :param learning_starts: How many random-action steps to collect before learning starts
    :param batch_size: Minibatch size B of each gradient update (each batch gives B^2 critic pairs)
    :param transitions_per_episode: Transitions of one episode in each batch. 1 (the paper code's batches, one
        transition per episode): independent draws, so a row's negatives are other episodes' goals, which a critic
        can tell apart by what stays fixed in an episode. k > 1: B / k episodes and k transitions of each, so that
        k - 1 of each row's negatives are goals from its own episode and the critic must also rank those.
        Each row is still a uniform draw of the buffer; the critic's optimum then divides ``p(g | s, a)`` by a
        mixture of the goals' marginal and its episode's own goals, in proportion ``(k - 1) / (B - 1)``.
    :param gamma: The discount factor of the future-goal distribution
    :param train_freq: Collect this many steps per env between two training phases
        (or a tuple of frequency and unit, like ``(16, "step")``)
    :param gradient_steps: Gradient steps of each training phase (-1: as many as env steps collected)
    :param loss: Critic objective: ``"nce"`` (binary NCE, the paper's default), ``"cpc"`` (InfoNCE over
        the goals of each row, appendix C), ``"cpc_backward"`` (InfoNCE over the state-actions of each
        goal), ``"cpc_symmetric"`` (the mean of both), ``"nce+c_learning"`` (appendix D: NCE plus
        C-learning's TD term), ``"c_learning"`` (the TD term alone, next-state positives) or ``"td_infonce"``
        (TD InfoNCE, Zheng et al. ICLR 2024: forward InfoNCE whose future is bootstrapped from the next state,
        with a goal-conditioned ``phi(s, a, g)``). The TD objectives keep a Polyak target critic and default to
        twin critics (``n_critics=2``). ``"model_based"`` is the paper's model-based baseline: instead of a
        contrastive critic, a mixture density ``log p(s_t+ = g | s, a)`` fit by maximum likelihood to the future
        goals (``FutureStateModel``; ``policy_kwargs["density_components"]`` Gaussians, ``DENSITY_COMPONENTS``
        by default), which the actor maximises as its critic.
    :param logsumexp_coef: Coefficient of the ``logsumexp^2`` regulariser of the InfoNCE losses
    :param tau: Polyak coefficient of the target critic of the TD objectives (0.005 in the paper)
    :param ent_coef: Entropy coefficient alpha of the actor loss: a float (0 for state-based tasks, as in
        the paper), or ``"auto"`` (``"auto_0.1"`` to start at 0.1) to learn it towards ``target_entropy``
    :param target_entropy: Target entropy when alpha is learned: a float, ``"auto"`` (``-dim(a)``, as for image
        tasks) or ``"auto_<k>"`` (``-k dim(a)``, e.g. ``"auto_0.5"`` as JaxGCRL)
    :param random_goal_fraction: Fraction of actor-loss goals that are random goals (the goals of other
        transitions of the batch); the rest are the transitions' own future goals. 0.5 as in the paper's code
        (its Table 2 says 1.0, which measures worse on PointReach: benchmarks/experiments/ablations.md); 0.0
        offline (Table 3).
    :param double_actor_batch: If True (the paper's code), the actor loss sees every row twice, with its own
        future goal and with a random goal, the two halves weighted ``1 - random_goal_fraction`` and
        ``random_goal_fraction``; if False, each row gets one goal, random with probability ``random_goal_fraction``.
        Models whose saved settings lack this option train on with the current default
    :param bc_coef: Weight of behaviour cloning in the actor loss, ``bc_coef * -log pi(a_data | s, g) +
        (1 - bc_coef) * actor_loss`` (0.05 for offline training in the paper's code; 0 online), below 1: cloning alone
        is ``sb3_contrastive.GCBC``
    :param relabel_epsilon: Filtered relabeling (Sec. 4.5): train only on transitions whose action is about
        as likely under the relabelled goal as under the commanded one,
        ``|log pi(a | s, g) - log pi(a | s, g_commanded)| <= relabel_epsilon``. None (the paper's default): no filter.
    :param image_shift: DrQ's augmentation (Kostrikov et al. 2021): every image of a training batch (image
        observations and image goals) is shifted by its own random offset of up to ``image_shift`` pixels, the
        border replicated. 0 (the paper's contrastive RL): off
    :param precision: Arithmetic of the gradient updates: ``"float32"`` (the paper's), or ``"bfloat16"``, mixed
        precision: the networks' matmuls and convolutions in bfloat16 (``torch.autocast``, convolution weights
        channels-last), their weights, the logits, the action distributions and the losses in float32. On CPUs with
        bfloat16 matrix units (Intel AMX) image updates run about 1.6 times as fast
        (benchmarks/experiments/image_update_costs.md); on other CPUs measure first (``python -m benchmarks.speed
        --costs``). Collection runs in float32 either way
    :param step_envs_while_training: If True, each rollout's first env step is sent before the training phase and
        collected after it (its actions from the policy before those updates), so that envs in worker processes
        (``SubprocVecEnv``) step while the gradient steps run; the updates per env step are unchanged. False: SB3's
        loop, step then train
    :param replay_buffer_class: Replay buffer class (an ``EpisodicGoalBuffer`` subclass)
    :param replay_buffer_kwargs: Keyword arguments of the replay buffer
    :param policy_kwargs: Keyword arguments of the policy (``net_arch``, ``repr_dim``, ``n_critics``,
        ``state_keys``, ``goal_key``, ``achieved_goal_key``, ...); ``CRL_POLICY_DEFAULTS`` fills those it does not set
    :param stats_window_size: Window size for the rollout logging, in episodes
    :param tensorboard_log: The log location for tensorboard (if None, no logging)
    :param verbose: Verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run ("auto": cuda when available)
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    # Image keys get the Nature CNN through CombinedExtractor, so one policy serves state and image tasks.
    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MultiInputPolicy": MultiInputPolicy,
        "CnnPolicy": MultiInputPolicy,
    }
    policy: ContrastivePolicy
    replay_buffer: EpisodicGoalBuffer | None  # type: ignore[assignment]

    def __init__(
        self,
        policy: str | type[ContrastivePolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        actor_learning_rate: float | Schedule | None = None,
        buffer_size: int = 1_000_000,
        learning_starts: int = 10_000,
        batch_size: int = 256,
        transitions_per_episode: int = 1,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 16,
        gradient_steps: int = 16,
        loss: str = "nce",
        logsumexp_coef: float = 1e-2,
        tau: float = 0.005,
        ent_coef: str | float = 0.0,
        target_entropy: str | float = "auto",
        random_goal_fraction: float = 0.5,
        double_actor_batch: bool = True,
        bc_coef: float = 0.0,
        relabel_epsilon: float | None = None,
        image_shift: int = 0,
        precision: str = "float32",
        step_envs_while_training: bool = False,
        replay_buffer_class: type[EpisodicGoalBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        policy_kwargs: dict[str, Any] | None = None,
        stats_window_size: int = 100,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ):
        super().__init__(
            policy,
            env,
            learning_rate,
            buffer_size,
            learning_starts,
            batch_size,
            gamma,
            train_freq,
            gradient_steps,
            random_goal_fraction,
            double_actor_batch,
            image_shift,
            precision,
            step_envs_while_training,
            replay_buffer_class=replay_buffer_class,
            replay_buffer_kwargs=replay_buffer_kwargs,
            policy_kwargs={**CRL_POLICY_DEFAULTS, **(policy_kwargs or {})},
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            seed=seed,
            device=device,
            supported_action_spaces=(spaces.Box,),
        )
        if bc_coef == 1.0:
            raise ValueError(
                "bc_coef=1 is goal-conditioned behaviour cloning, which trains no critic: use sb3_contrastive.GCBC "
                "(its defaults are the GCBC preset's settings), or bc_coef < 1 to add cloning to the actor loss."
            )
        settings = dict(loss=loss, logsumexp_coef=logsumexp_coef, tau=tau, ent_coef=ent_coef, target_entropy=target_entropy)
        check_options(settings, policy_kwargs or {}, None if self.env is None else self.observation_space)
        self.actor_learning_rate = actor_learning_rate
        self.transitions_per_episode = transitions_per_episode
        self.loss = loss
        self.logsumexp_coef = logsumexp_coef
        self.tau = tau
        self.ent_coef = ent_coef
        self.target_entropy = target_entropy
        self.bc_coef = bc_coef
        self.relabel_epsilon = relabel_epsilon
        self.log_ent_coef: th.Tensor | None = None
        self.ent_coef_optimizer: th.optim.Adam | None = None
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if not (isinstance(self.policy_class, type) and issubclass(self.policy_class, ContrastivePolicy)):
            raise TypeError(
                f"The policy {self.policy_class} is not a ContrastivePolicy: a zip saved by another algorithm "
                "must be loaded with that algorithm's class (e.g. SAC.load), not ContrastiveRL.load."
            )
        self._check_batch_settings()
        for name in ("bc_coef", "tau"):
            if not 0.0 <= getattr(self, name) <= 1.0:
                raise ValueError(f"{name} must lie in [0, 1], got {getattr(self, name)}.")
        if not (isinstance(self.transitions_per_episode, int) and 1 <= self.transitions_per_episode <= self.batch_size):
            raise ValueError(
                f"transitions_per_episode must be an int from 1 (independent transitions) to batch_size "
                f"({self.batch_size}), got {self.transitions_per_episode!r}."
            )
        if self.relabel_epsilon is not None and self.relabel_epsilon < 0:
            raise ValueError(f"relabel_epsilon must be None (no filter) or >= 0, got {self.relabel_epsilon}.")
        if CRITIC_LOSSES[self.loss].td:
            # Saved in the model's policy_kwargs, so that loading rebuilds the same networks. TD InfoNCE's critic
            # reads the goal in phi too, as its code's does (phi(s, a, g) . psi(s_future)) unless policy_kwargs say not.
            goal_conditioned = {"goal_conditioned_critic": True} if self.loss == "td_infonce" else {}
            self.policy_kwargs = {"n_critics": 2, **goal_conditioned, **self.policy_kwargs, "target_critic": True}
        elif self.loss == "model_based":
            self.policy_kwargs = {"density_components": DENSITY_COMPONENTS, **self.policy_kwargs}
            if self.policy_kwargs["density_components"] < 1:
                raise ValueError("loss='model_based' fits a mixture density: density_components must be >= 1.")
        if self.loss != "model_based" and self.policy_kwargs.get("density_components"):
            raise ValueError(
                "density_components builds the model-based baseline's critic: use loss='model_based' with it, "
                f"not {self.loss!r}."
            )
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self._make_policy()
        self.actor = self.policy.actor
        self.critic = self.policy.critic
        self.critic_target = self.policy.critic_target
        if self.critic_target is not None:
            self._critic_running_stats = get_parameters_by_name(self.critic, ["running_"])
            self._critic_target_running_stats = get_parameters_by_name(self.critic_target, ["running_"])
        self._convert_train_freq()
        # Without an env (e.g. `load` for evaluation) no buffer is allocated; `_setup_learn` builds it when needed.
        if self.env is not None:
            self._setup_replay_buffer()
        self._setup_entropy_coefficient()
        if self.random_state is not None:  # a loaded model: its generators go on from where they were saved
            set_random_state(self.random_state, self.action_space)

    def _setup_entropy_coefficient(self) -> None:
        """The entropy coefficient: a fixed tensor, or a learned one with its optimiser and target entropy."""
        if isinstance(self.target_entropy, str):
            if not re.fullmatch(r"auto(_[0-9.]+)?", self.target_entropy):
                raise ValueError(
                    f"target_entropy must be a float, 'auto' or 'auto_<k>' (-k dim(a)), got {self.target_entropy!r}."
                )
            per_dim = float(self.target_entropy.split("_")[1]) if "_" in self.target_entropy else 1.0
            self.target_entropy = -per_dim * float(np.prod(self.action_space.shape))  # type: ignore[arg-type]
        self.target_entropy = float(self.target_entropy)
        if isinstance(self.ent_coef, str) and self.ent_coef.startswith("auto"):
            init_value = float(self.ent_coef.split("_")[1]) if "_" in self.ent_coef else 1.0
            if init_value <= 0:
                raise ValueError(f"The initial value of ent_coef must be positive, got {self.ent_coef!r}.")
            self.log_ent_coef = th.log(th.full((1,), init_value, device=self.device)).requires_grad_(True)
            self.ent_coef_optimizer = th.optim.Adam([self.log_ent_coef], lr=self.lr_schedule(1))
        else:
            self.ent_coef_tensor = th.tensor(float(self.ent_coef), device=self.device)

    def _setup_lr_schedule(self) -> None:
        super()._setup_lr_schedule()
        lr = self.actor_learning_rate
        self.actor_lr_schedule = self.lr_schedule if lr is None else FloatSchedule(lr)

    def _update_learning_rate(self, optimizers: list[th.optim.Optimizer] | th.optim.Optimizer) -> None:
        optimizers = optimizers if isinstance(optimizers, list) else [optimizers]
        super()._update_learning_rate([optimizer for optimizer in optimizers if optimizer is not self.actor.optimizer])
        if self.actor.optimizer in optimizers:
            actor_lr = self.actor_lr_schedule(self._current_progress_remaining)
            update_learning_rate(self.actor.optimizer, actor_lr)
            if self.actor_learning_rate is not None:
                self.logger.record("train/actor_learning_rate", actor_lr)

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        assert self.replay_buffer is not None
        if self.replay_buffer.n_transitions == 0:
            return  # Goals are future states: learning waits for the first finished episode.
        self.policy.set_training_mode(True)
        optimizers = [self.actor.optimizer, self.critic.optimizer]
        self._update_learning_rate([*optimizers, *([self.ent_coef_optimizer] if self.ent_coef_optimizer else [])])
        if self.bc_coef == 1.0:
            raise ValueError(
                "This model was saved with bc_coef=1, behaviour cloning, which is now its own algorithm: train a "
                "sb3_contrastive.GCBC instead (its defaults are the GCBC preset's settings)."
            )
        objective, actor_params = CRITIC_LOSSES[self.loss], list(self.actor.parameters())
        logs: dict[str, list[Any]] = defaultdict(list)
        last_batch = None  # the last batch's logits and representations, for _record
        for _ in range(gradient_steps):
            data = self.replay_buffer.sample(
                batch_size,
                env=self._vec_normalize_env,
                next_state_fraction=objective.next_state_fraction(self.gamma),
                next_observations=objective.td,
                transitions_per_episode=self.transitions_per_episode,
            )
            if self.relabel_epsilon is not None:
                data = self._filter_relabelled(data, self.relabel_epsilon)
                logs["relabel_kept_fraction"].append(len(data.actions) / batch_size)
                if len(data.actions) < 2:
                    continue  # Nothing to contrast.
            data = self._augment(data)
            with autocast(self.device, self.precision):  # the forward passes; the backward ones run outside
                states = self.policy.state(data.observations)
                # Random goals: row i takes the goal of row i - 1. A goal-conditioned phi (TD InfoNCE) reads them.
                random_goals = data.goals.roll(1, dims=0)
                state_features = self.critic.state_features(self.policy.critic_input(states, random_goals))
                goal_features = self.critic.goal_features({self.policy.goal_key: data.goals})
                phi = self.critic.phi_from_features(state_features, data.actions)
                psi = self.critic.psi_from_features(goal_features)
                critic_loss, logits, critic_logs = objective.loss(self, data, phi, psi, random_goals)
                last_batch = (logits, phi, psi)
                actor_loss, log_prob, ent_coef = self._actor_loss(data, states, state_features, goal_features, psi.detach())
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.actor.optimizer.zero_grad()
            # Only the actor's gradients: the critic is not trained through the actor loss.
            actor_loss.backward(inputs=actor_params)
            for optimizer in (self.critic.optimizer, self.actor.optimizer):
                optimizer.step()
            if self.critic_target is not None:
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                # Running statistics (batch norm's, ImageCentering's) are copied, as SB3's SAC copies batch norm's.
                polyak_update(self._critic_running_stats, self._critic_target_running_stats, 1.0)
            if self.ent_coef_optimizer is not None and self.log_ent_coef is not None:
                ent_coef_loss = -(self.log_ent_coef * (log_prob.detach() + self.target_entropy)).mean()
                self.ent_coef_optimizer.zero_grad()
                ent_coef_loss.backward()
                self.ent_coef_optimizer.step()
            for name, value in {**critic_logs, "critic_loss": critic_loss, "actor_loss": actor_loss}.items():
                logs[name].append(value.detach())
            logs["entropy"].append(-log_prob.detach().mean())
            logs["ent_coef"].append(ent_coef)
        self._n_updates += gradient_steps
        self._record(logs, last_batch)

    def _record(self, logs: dict[str, list[Any]], last_batch: tuple[th.Tensor | None, th.Tensor, th.Tensor] | None) -> None:
        """Log the means of a training phase's values, and how the last batch's logits separate its positives."""
        if "critic_loss" in logs and not np.isfinite(critic_loss := th.stack(logs["critic_loss"]).mean().item()):
            raise FloatingPointError(
                f"The critic loss became {critic_loss} after {self._n_updates} gradient steps: "
                "lower the learning rate, or normalise large observations (VecNormalize)."
            )
        for name, values in logs.items():
            self.logger.record(f"train/{name}", float(np.mean([float(value) for value in values])))
        if last_batch is None:
            return
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        logits, phi, psi = last_batch
        if logits is None:  # the model-based critic: the last batch's matrix, for the same statistics
            with th.no_grad():
                logits = self.critic.logits(phi.detach(), psi)
        for name, value in logit_separation(logits.detach()).items():
            self.logger.record(f"train/{name}", value)

    def _actor_loss(
        self,
        data: GoalReplayBufferSamples,
        states: dict[str, th.Tensor],
        state_features: th.Tensor,
        goal_features: th.Tensor,
        goal_psi: th.Tensor,
    ) -> tuple[th.Tensor, th.Tensor, th.Tensor]:
        """
        The actor's loss: maximise ``f(s, a ~ pi(s, g), g)``, with ``g`` another row's goal (random) or the row's own
        (``_actor_batch``), less the entropy term and plus behaviour cloning when they are on.

        :param data: The batch
        :param states: Its state keys
        :param state_features: The critic's features of the states (of ``phi``'s input)
        :param goal_features: The critic's features of the batch's goals
        :param goal_psi: The critic's representations of those goals, detached
        :return: The loss, the log-probabilities of the actor's actions, and the entropy coefficient
        """
        rows, goal_index, weights = self._actor_batch(len(data.goals), data.goals.device)
        # The state encoder is shared with the critic pass; the actor's loss must not train it.
        if self.policy.goal_conditioned_critic:
            actor_states = {key: value[rows] for key, value in states.items()}
            with th.no_grad():
                actor_features = self.critic.state_features(self.policy.critic_input(actor_states, data.goals[goal_index]))
        else:
            actor_features = state_features.detach()[rows]
        actions_pi, log_prob = self.actor.action_log_prob_from_features(
            self.policy.actor_features(states, data.goals, rows, goal_index, state_features, goal_features)
        )
        phi_pi = self.critic.phi_from_features(actor_features, actions_pi)
        if self.loss == "td_infonce":
            # Its code's actor loss: each row's goal classified among the batch's goals, a softmax over them.
            q_matrix = self.critic.logits(phi_pi, goal_psi).min(dim=0).values
            q_pi = -F.cross_entropy(q_matrix, goal_index, reduction="none")
        else:
            q_pi = self.critic.logits(phi_pi, goal_psi[:, goal_index], pairwise=False).min(dim=0).values
        ent_coef = self.ent_coef_tensor if self.log_ent_coef is None else th.exp(self.log_ent_coef.detach())
        actor_loss = ent_coef * log_prob - q_pi
        if self.bc_coef > 0:
            # The dataset's action under the same goal-conditioned distribution.
            bc_loss = -self.actor.action_dist.log_prob(data.actions[rows])
            actor_loss = self.bc_coef * bc_loss + (1 - self.bc_coef) * actor_loss
        return (actor_loss * weights).sum() / weights.sum(), log_prob, ent_coef

    def learn(
        self: SelfContrastiveRL,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "ContrastiveRL",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfContrastiveRL:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        return [
            *super()._excluded_save_params(),
            "actor",
            "critic",
            "critic_target",
            "_critic_running_stats",
            "_critic_target_running_stats",
        ]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        state_dicts = ["policy", "actor.optimizer", "critic.optimizer"]
        if self.ent_coef_optimizer is not None:
            return [*state_dicts, "ent_coef_optimizer"], ["log_ent_coef"]
        return state_dicts, ["ent_coef_tensor"]
