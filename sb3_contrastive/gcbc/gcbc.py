"""Goal-conditioned behaviour cloning: the paper's GCBC baseline (its code's ``use_gcbc``)."""

from typing import Any, ClassVar, TypeVar

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, MaybeCallback, Schedule

from sb3_contrastive.common.buffers import EpisodicGoalBuffer
from sb3_contrastive.common.off_policy import GoalOffPolicyAlgorithm
from sb3_contrastive.common.policies import POLICY_DEFAULTS
from sb3_contrastive.common.precision import autocast
from sb3_contrastive.common.random_state import set_random_state
from sb3_contrastive.gcbc.policies import GCBCPolicy, MultiInputPolicy

SelfGCBC = TypeVar("SelfGCBC", bound="GCBC")


class GCBC(GoalOffPolicyAlgorithm):
    """
    Goal-conditioned behaviour cloning: the actor maximises ``log pi(a | s, g)`` of the buffer's actions ``a`` under
    goals ``g`` relabelled from the same episode's future (each transition's own geometric future goal by default,
    the paper's GCBC baseline). No critic, no reward. Online it clones its own past behaviour, as the paper's
    baseline does; offline (``load_dataset``, ``learn_offline``) it clones the dataset's.

    Paper: https://arxiv.org/abs/2206.07568 (its GCBC baseline, Table 2 and Fig. 4).

    :param policy: The policy model to use (``"MultiInputPolicy"`` or a ``GCBCPolicy`` subclass)
    :param env: The goal-conditioned environment (Dict observations), or None for loading trained models
    :param learning_rate: Adam learning rate of the actor (can be a function of the remaining progress)
    :param buffer_size: Size of the replay buffer, in stored states
    :param learning_starts: How many random-action steps to collect before learning starts
    :param batch_size: Minibatch size of each gradient update
    :param gamma: The discount factor of the relabelled goals' geometric offsets
    :param train_freq: Collect this many steps per env between two training phases
    :param gradient_steps: Gradient steps of each training phase (-1: as many as env steps collected)
    :param random_goal_fraction: Fraction of rows that clone under another row's goal instead of their own future
        goal (0: the paper's GCBC)
    :param double_actor_batch: Whether every row is cloned twice, under its own goal and another row's
    :param image_shift: DrQ's random shift of every image of a batch, in pixels (0: off)
    :param precision: ``"float32"`` or ``"bfloat16"`` mixed precision of the updates
    :param step_envs_while_training: If True, each rollout's first env step is sent before the training phase and
        collected after it (its actions from the policy before those updates), so that envs in worker processes
        (``SubprocVecEnv``) step while the gradient steps run; the updates per env step are unchanged. False: SB3's
        loop, step then train
    :param replay_buffer_class: Replay buffer class (an ``EpisodicGoalBuffer`` subclass)
    :param replay_buffer_kwargs: Keyword arguments of the replay buffer
    :param policy_kwargs: Keyword arguments of the policy; ``POLICY_DEFAULTS`` fills those it does not set
    :param stats_window_size: Window size for the rollout logging, in episodes
    :param tensorboard_log: The log location for tensorboard (if None, no logging)
    :param verbose: Verbosity level: 0 for no output, 1 for info messages, 2 for debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {
        "MultiInputPolicy": MultiInputPolicy,
        "CnnPolicy": MultiInputPolicy,
    }
    policy: GCBCPolicy

    def __init__(
        self,
        policy: str | type[GCBCPolicy],
        env: GymEnv | str | None,
        learning_rate: float | Schedule = 3e-4,
        buffer_size: int = 1_000_000,
        learning_starts: int = 10_000,
        batch_size: int = 256,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 16,
        gradient_steps: int = 16,
        random_goal_fraction: float = 0.0,
        double_actor_batch: bool = False,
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
            policy_kwargs={**POLICY_DEFAULTS, **(policy_kwargs or {})},
            stats_window_size=stats_window_size,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            seed=seed,
            device=device,
            supported_action_spaces=(spaces.Box,),
        )
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if not (isinstance(self.policy_class, type) and issubclass(self.policy_class, GCBCPolicy)):
            raise TypeError(
                f"The policy {self.policy_class} is not a GCBCPolicy: a zip saved by another algorithm must be loaded "
                "with that algorithm's class (e.g. ContrastiveRL.load), not GCBC.load."
            )
        self._check_batch_settings()
        self._setup_lr_schedule()
        self.set_random_seed(self.seed)
        self._make_policy()
        self.actor = self.policy.actor
        self._convert_train_freq()
        # Without an env (e.g. `load` for evaluation) no buffer is allocated; `_setup_learn` builds it when needed.
        if self.env is not None:
            self._setup_replay_buffer()
        if self.random_state is not None:  # a loaded model: its generators go on from where they were saved
            set_random_state(self.random_state, self.action_space)

    def train(self, gradient_steps: int, batch_size: int = 256) -> None:
        assert self.replay_buffer is not None
        if self.replay_buffer.n_transitions == 0:
            return  # Goals are future states: learning waits for the first finished episode.
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.actor.optimizer)
        actor_losses = []
        for _ in range(gradient_steps):
            data = self._augment(self.replay_buffer.sample(batch_size, env=self._vec_normalize_env))
            with autocast(self.device, self.precision):
                states = self.policy.state(data.observations)
                rows, goal_index, weights = self._actor_batch(len(data.goals), data.goals.device)
                features = self.policy.actor_features(states, data.goals, rows, goal_index)
                distribution = self.actor.action_dist.proba_distribution(*self.actor.dist_params_from_features(features))
                actor_loss = -(distribution.log_prob(data.actions[rows]) * weights).sum() / weights.sum()
            self.actor.optimizer.zero_grad()
            actor_loss.backward()
            self.actor.optimizer.step()
            actor_losses.append(actor_loss.detach())
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/actor_loss", th.stack(actor_losses).mean().item())

    def learn(
        self: SelfGCBC,
        total_timesteps: int,
        callback: MaybeCallback = None,
        log_interval: int = 4,
        tb_log_name: str = "GCBC",
        reset_num_timesteps: bool = True,
        progress_bar: bool = False,
    ) -> SelfGCBC:
        return super().learn(
            total_timesteps=total_timesteps,
            callback=callback,
            log_interval=log_interval,
            tb_log_name=tb_log_name,
            reset_num_timesteps=reset_num_timesteps,
            progress_bar=progress_bar,
        )

    def _excluded_save_params(self) -> list[str]:
        return [*super()._excluded_save_params(), "actor"]

    def _get_torch_save_params(self) -> tuple[list[str], list[str]]:
        return ["policy", "actor.optimizer"], []
